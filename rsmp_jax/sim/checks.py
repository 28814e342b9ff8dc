"""Checks every generated scene passes before use: `scene_problems(scene)` -> list of str (empty = ok).

- at least MIN_LABELLED of the cells inside the building's bounding box are labelled (not void);
- every room has navigable floor for the agent (radius AGENT_RADIUS) in the one connected
  component the agent explores (so all rooms are reachable through the doors);
- every one of the house's rooms has at least MIN_FREE of its floor free.
"""

import numpy as np

from rsmp_jax.classes import VOID
from rsmp_jax.sim.agent import navigable

MIN_LABELLED = 0.9
MIN_FREE = 0.25
AGENT_RADIUS = 0.18


def scene_problems(scene) -> list:
    problems = []
    inside = np.argwhere(scene.labels != VOID)
    if inside.size == 0:
        return ["scene is all void"]
    (r0, c0), (r1, c1) = inside.min(0), inside.max(0) + 1
    labelled = np.mean(scene.labels[r0:r1, c0:c1] != VOID)
    if labelled < MIN_LABELLED:
        problems.append(f"only {labelled:.0%} of the building is labelled")
    nav = navigable(scene, AGENT_RADIUS)
    for room in scene.rooms:
        a, b, c, d = room.box
        if not nav[a:c, b:d].any():
            problems.append(f"{room.kind} at cells {room.box} is not reachable")
        free = np.mean(scene.heights[a:c, b:d] == 0)
        if free < MIN_FREE:
            problems.append(f"{room.kind} at cells {room.box} has only {free:.0%} free floor")
    return problems
