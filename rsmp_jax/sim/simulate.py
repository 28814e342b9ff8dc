"""Simulating one episode: `simulate_episode(scene, seed, config)` -> `rsmp_jax.sim.episode.Episode`.

The agent of `rsmp_jax.sim.agent` explores `scene` for `config.steps` steps from a start drawn
with `seed`; the renderer draws all steps in one vmapped call from the true poses; optional noise
is then added to the recorded poses and depths. `SimConfig` is plain data (camera, motion, noise,
timing); `sim_config(plain)` builds one from a protocol's dict. Lengths metres, angles radians.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from rsmp_jax.frames import camera_to_body
from rsmp_jax.sim.agent import explore
from rsmp_jax.sim.episode import Episode
from rsmp_jax.sim.render import Camera, render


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


def sim_config(plain: dict) -> SimConfig:
    """SimConfig from plain data (a dataset protocol's "sim" section; "camera" a dict of Camera fields)."""
    plain = dict(plain)
    if "camera" in plain:
        plain["camera"] = Camera(**plain["camera"])
    return SimConfig(**plain)
