"""Episodes: T steps of an RGB-D-semantic camera on a moving agent, as plain numpy arrays.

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

Importing this module loads numpy only (no JAX), so MCAP readers and writers can use it;
`rsmp_jax.sim.simulate` makes Episodes.
"""

from dataclasses import dataclass

import numpy as np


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
