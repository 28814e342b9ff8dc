"""An omnidirectional (Mecanum) robot on the building's floor, with actuation noise and collisions.

State is a frozen `RobotState`: pose (3,) world (x, y, yaw) m / rad, path length m, collisions
(count of blocked steps). A command is a body-frame velocity (vx forward, vy left m/s, wz rad/s)
held for `dt` s. Noise: each component is scaled by (1 + noise_scale * N(0, 1)), and the yaw gets
an extra noise_yaw * N(0, 1) rad a step; randomness comes from the numpy Generator passed in.
A step whose end position would bring the robot's disc (radius m) within an occupied cell is
blocked: the robot turns but does not translate, and the collision counter goes up.

    world = make_world(grid, radius)             # clearance map from the rasterised building
    state = init(pose)
    state = step(world, state, command, rng, robot_cfg)
"""

from dataclasses import dataclass, replace

import cv2
import numpy as np

from rsmp_jax.nav.building import occupancy


@dataclass(frozen=True)
class World:
    clearance: np.ndarray   # (Hs, Ws) float32: distance in m from each cell centre to the nearest obstacle
    resolution: float
    radius: float

    def free(self, xy) -> bool:
        r, c = int(xy[1] / self.resolution), int(xy[0] / self.resolution)
        if not (0 <= r < self.clearance.shape[0] and 0 <= c < self.clearance.shape[1]):
            return False
        return bool(self.clearance[r, c] >= self.radius)


@dataclass(frozen=True)
class RobotState:
    pose: np.ndarray        # (3,) x, y, yaw
    path_length: float
    collisions: int


def make_world(grid: dict, radius: float) -> World:
    free = (~occupancy(grid)).astype(np.uint8)
    dist = cv2.distanceTransform(free, cv2.DIST_L2, 5).astype(np.float32) * grid["resolution"]
    return World(dist, float(grid["resolution"]), float(radius))


def init(pose) -> RobotState:
    return RobotState(np.asarray(pose, np.float64), 0.0, 0)


def step(world: World, state: RobotState, command, rng: np.random.Generator, cfg: dict) -> RobotState:
    vx, vy, wz = np.asarray(command, np.float64) * (1.0 + cfg["noise_scale"] * rng.standard_normal(3))
    dt = cfg["dt"]
    x, y, yaw = state.pose
    mid = yaw + 0.5 * wz * dt  # integrate the body velocity at the mid-step heading
    dx = (np.cos(mid) * vx - np.sin(mid) * vy) * dt
    dy = (np.sin(mid) * vx + np.cos(mid) * vy) * dt
    new_yaw = (yaw + wz * dt + (cfg["noise_yaw"] * rng.standard_normal() if np.any(command) else 0.0) + np.pi) % (2 * np.pi) - np.pi
    target = np.array([x + dx, y + dy])
    if world.free(target):
        return RobotState(np.array([target[0], target[1], new_yaw]), state.path_length + float(np.hypot(dx, dy)), state.collisions)
    return replace(state, pose=np.array([x, y, new_yaw]), collisions=state.collisions + 1)
