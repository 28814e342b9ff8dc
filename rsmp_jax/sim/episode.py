"""Episodes: T steps of an RGB-D-semantic camera on a moving agent, and how to simulate one.

`Episode` (the contract of docs/conventions.md), a frozen dataclass of numpy arrays:

| field | shape, dtype | meaning |
|---|---|---|
| rgb | (T, h, w, 3) uint8 | colour image |
| depth | (T, h, w) float32 | z-depth in metres along the optical axis; 0 = no return |
| semantic | (T, h, w) uint8 | class id per pixel |
| intrinsics | (3, 3) float64 | pinhole K |
| cam_to_body | (4, 4) float64 | optical -> body transform |
| poses | (T, 3) float64 | body pose (x, y, yaw) in the world (noisy if pose noise is on) |
| stamps | (T,) int64 | nanoseconds since the episode start |
| scene_seed, episode_seed | int | what regenerates it |

`simulate_episode(scene, seed, config)`: the agent of `rsmp_jax.sim.agent` explores `scene` for
`config.steps` steps from a start drawn with `seed`; the renderer draws all steps in one vmapped
call from the true poses; optional noise is then added to the recorded poses and depths.
`SimConfig` is plain data (camera, motion, noise, timing).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from rsmp_jax.sim.render import Camera


@dataclass(frozen=True, eq=False)
class Episode:
    rgb: np.ndarray
    depth: np.ndarray
    semantic: np.ndarray
    intrinsics: np.ndarray
    cam_to_body: np.ndarray
    poses: np.ndarray
    stamps: np.ndarray
    scene_seed: int
    episode_seed: int

    def __post_init__(self):
        t, h, w = np.shape(self.depth)
        expected = {"rgb": ((t, h, w, 3), np.uint8), "depth": ((t, h, w), np.float32),
                    "semantic": ((t, h, w), np.uint8), "intrinsics": ((3, 3), np.float64),
                    "cam_to_body": ((4, 4), np.float64), "poses": ((t, 3), np.float64),
                    "stamps": ((t,), np.int64)}
        for name, (shape, dtype) in expected.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise ValueError(f"Episode.{name} has shape {value.shape}, expected {shape}")
            object.__setattr__(self, name, np.ascontiguousarray(value, dtype=dtype))
        object.__setattr__(self, "scene_seed", int(self.scene_seed))
        object.__setattr__(self, "episode_seed", int(self.episode_seed))

    @property
    def steps(self) -> int:
        return self.depth.shape[0]


@dataclass(frozen=True)
class SimConfig:
    """Episode simulation settings. Lengths metres, angles radians, times seconds."""
    camera: Camera = field(default_factory=Camera)
    steps: int = 10                # observations per episode (the start pose counts)
    forward_m: float = 0.25        # Habitat's move_forward
    turn_min: float = math.radians(10.0)  # each turn is uniform in [turn_min, turn_max]
    turn_max: float = math.radians(30.0)
    agent_radius_m: float = 0.18
    step_period_s: float = 0.5     # time between observations
    pose_noise_m: float = 0.0      # per-step std of the recorded odometry drift in x and y
    pose_noise_rad: float = 0.0    # per-step std of the recorded yaw drift
    depth_noise: float = 0.0       # relative std of multiplicative depth noise
    lighting: float = 1.0          # light level multiplying the shading


def simulate_episode(scene, seed: int, config: SimConfig = SimConfig()) -> Episode:
    """One exploring episode in `scene`, deterministic in (scene, seed, config)."""
    from rsmp_jax.frames import camera_to_body
    from rsmp_jax.sim.agent import explore
    from rsmp_jax.sim.render import render

    rng = np.random.default_rng([int(seed), 7])
    poses = explore(scene, rng, config)
    frames = render(scene, poses, config.camera, lighting=config.lighting)
    depth, recorded = frames["depth"], poses.copy()
    if config.depth_noise > 0:
        depth = np.where(depth > 0, depth * (1.0 + config.depth_noise * rng.standard_normal(depth.shape)), 0.0)
        depth = np.clip(depth, 0.0, config.camera.max_depth).astype(np.float32)
    if config.pose_noise_m > 0 or config.pose_noise_rad > 0:
        drift = rng.standard_normal((config.steps, 3)) * [config.pose_noise_m, config.pose_noise_m,
                                                           config.pose_noise_rad]
        drift[0] = 0.0  # the episode's frame is its start: drift accumulates from there
        recorded += np.cumsum(drift, axis=0)
    cam = config.camera
    return Episode(rgb=frames["rgb"], depth=depth, semantic=frames["semantic"],
                   intrinsics=cam.intrinsics(), cam_to_body=camera_to_body(cam.height_m, cam.pitch),
                   poses=recorded, stamps=np.arange(config.steps, dtype=np.int64) * int(config.step_period_s * 1e9),
                   scene_seed=scene.seed, episode_seed=seed)
