"""`generate_scene(seed)`: a procedural house (rsmp_jax.sim.layout), checked (rsmp_jax.sim.checks).

Deterministic in the seed; each attempt uses its own random stream, and a house that fails its
checks is rebuilt, a bounded number of times. Seeds come from `rsmp_jax.sim.scene.scene_seeds`.
"""

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.sim.checks import scene_problems
from rsmp_jax.sim.layout import build_house
from rsmp_jax.sim.scene import Scene


def generate_scene(seed: int, max_attempts: int = 8) -> Scene:
    """A checked procedural house, deterministic in `seed`. Each attempt uses its own random
    stream; after `max_attempts` failed checks raises UserError naming the seed and the reasons."""
    reasons = []
    for attempt in range(max_attempts):
        rng = np.random.default_rng([int(seed), attempt])
        built = build_house(rng)
        problems = built["problems"]
        if not problems:
            scene = Scene(labels=built["labels"], heights=built["heights"], bottoms=built["bottoms"],
                          material=built["material"], floor_material=built["floor_material"],
                          resolution=built["resolution"], ceiling_height=built["ceiling_height"],
                          rooms=built["rooms"], seed=int(seed))
            problems = scene_problems(scene)
            if not problems:
                return scene
        reasons.append(f"attempt {attempt}: {'; '.join(problems)}")
    raise UserError(f"scene seed {seed}: no valid house after {max_attempts} attempts ({' | '.join(reasons)})")
