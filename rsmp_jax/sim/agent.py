"""Agent motion: Habitat-like discrete actions on a Scene, collision-free, exploring.

The agent is a disc of `config.agent_radius_m` metres. A cell blocks it where something stands
lower than `CLEARANCE` m (heights > 0 and bottoms < CLEARANCE: walls, furniture, not door
lintels) or where the scene is void. `navigable(scene, radius)` (Hs, Ws) bool is the free space
eroded by the radius, restricted to its largest connected component (the cells every room is
reached from). Actions: move forward `config.forward_m` (only if the whole straight move stays
navigable), turn left or right by an angle uniform in [turn_min, turn_max] rad.

`explore(scene, rng, config)` -> poses (T, 3) float64 world (x, y, yaw): a start drawn
uniformly on the navigable cells, facing the most open of START_HEADINGS random headings, then
T - 1 actions of a policy that mostly goes forward while MARGIN_M of free space would remain
ahead, and otherwise turns towards the more open side (continuing that way until the view opens).
"""

import functools

import cv2
import numpy as np

from rsmp_jax.classes import VOID

CLEARANCE = 1.6   # metres: solids whose bottom is higher do not block the agent
LOOK_M = 2.0      # how far the policy looks ahead
MARGIN_M = 0.5    # free space it keeps in front of it after a forward move
START_HEADINGS = 4  # random headings the start chooses from


def obstacles(scene) -> np.ndarray:
    return ((scene.heights > 0) & (scene.bottoms < CLEARANCE)) | (scene.labels == VOID)


@functools.lru_cache(maxsize=8)  # scenes hash by identity and are read-only
def navigable(scene, radius: float) -> np.ndarray:
    k = 2 * int(np.ceil(radius / scene.resolution)) + 1
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    free = cv2.dilate(obstacles(scene).astype(np.uint8), disc) == 0
    count, comp = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    if count <= 1:
        return np.zeros_like(free)
    sizes = np.bincount(comp.ravel())
    sizes[0] = 0
    mask = comp == np.argmax(sizes)
    mask.setflags(write=False)
    return mask


def _free_along(nav, res, x, y, yaw, length):
    """Metres the agent can travel straight from (x, y) along yaw, up to `length`."""
    steps = np.arange(1, int(length / (0.5 * res)) + 1) * 0.5 * res
    r = np.floor((y + steps * np.sin(yaw)) / res).astype(int)
    c = np.floor((x + steps * np.cos(yaw)) / res).astype(int)
    ok = (r >= 0) & (r < nav.shape[0]) & (c >= 0) & (c < nav.shape[1])
    ok[ok] = nav[r[ok], c[ok]]
    blocked = np.flatnonzero(~ok)
    return length if blocked.size == 0 else (steps[blocked[0]] - 0.5 * res)


def explore(scene, rng, config) -> np.ndarray:
    nav = navigable(scene, config.agent_radius_m)
    rows, cols = np.nonzero(nav)
    if rows.size == 0:
        raise ValueError("scene has no navigable cell for the agent")
    i = rng.integers(rows.size)
    res = scene.resolution
    x, y = (cols[i] + 0.5) * res, (rows[i] + 0.5) * res
    headings = rng.uniform(-np.pi, np.pi, START_HEADINGS)  # start facing the most open of a few
    yaw = headings[np.argmax([_free_along(nav, res, x, y, h, LOOK_M) for h in headings])]
    pose = np.array([x, y, yaw])
    poses, turning = [pose.copy()], 0.0
    for _ in range(config.steps - 1):
        x, y, yaw = pose
        ahead = _free_along(nav, res, x, y, yaw, LOOK_M)
        if ahead >= config.forward_m + MARGIN_M and (turning == 0.0 or ahead >= LOOK_M) and rng.random() < 0.85:
            pose = pose + [config.forward_m * np.cos(yaw), config.forward_m * np.sin(yaw), 0.0]
            turning = 0.0
        else:  # turn towards the more open side, and keep turning that way until the view opens
            if turning == 0.0:
                left = _free_along(nav, res, x, y, yaw + np.pi / 3, LOOK_M)
                right = _free_along(nav, res, x, y, yaw - np.pi / 3, LOOK_M)
                turning = 1.0 if (left > right) == (rng.random() < 0.8) else -1.0
            pose = pose + [0.0, 0.0, turning * rng.uniform(config.turn_min, config.turn_max)]
            if ahead >= config.forward_m + MARGIN_M and rng.random() < 0.5:
                turning = 0.0
        pose[2] = (pose[2] + np.pi) % (2 * np.pi) - np.pi
        poses.append(pose.copy())
    return np.array(poses)
