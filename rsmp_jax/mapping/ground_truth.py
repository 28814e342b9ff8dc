"""Ground truth: the scene's complete semantic map cropped into the agent's egocentric frame.

`ground_truth_crop(scene_labels, scene_res, pose, config)`: scene_labels (Hs, Ws) int class ids
(`labels[r, c]` covers world x in [c res, (c+1) res), y in [r res, (r+1) res)), scene_res metres
per scene cell, pose (3,) world (x, y, yaw) -> (H, W) int32 labels: each egocentric cell takes
the scene cell under its centre (nearest neighbour, no blending of labels); cells outside the
scene are void (0). jax, one pose: vmap over the steps of an episode.
The matching "observed" mask comes with the accumulated map (`accumulator`).
"""

import jax.numpy as jnp

from rsmp_jax.classes import VOID
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.mapping.registration import cell_centres_world


def ground_truth_crop(scene_labels: jnp.ndarray, scene_res: float, pose, config: MapConfig) -> jnp.ndarray:
    hs, ws = scene_labels.shape
    world = cell_centres_world(pose, config.map_shape, config.resolution)
    r = jnp.floor(world[..., 1] / scene_res).astype(jnp.int32)
    q = jnp.floor(world[..., 0] / scene_res).astype(jnp.int32)
    inside = (r >= 0) & (r < hs) & (q >= 0) & (q < ws)
    labels = scene_labels[jnp.clip(r, 0, hs - 1), jnp.clip(q, 0, ws - 1)].astype(jnp.int32)
    return jnp.where(inside, labels, VOID)
