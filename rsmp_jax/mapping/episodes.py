"""Numpy in, numpy out: validated Episodes -> accumulated maps, scenes + poses -> ground truth.

- `validate_episode(episode, source)`: raises UserError("<source>: step <t>: <problem>") for
  mismatched shapes, non-finite or non-increasing poses/stamps, intrinsics that do not fit the
  image, labels outside 0..26. Depth values NaN, inf, 0 or negative are legal: no return.
- `accumulate(episode, config, source)` -> maps (T, H, W, 27) float32, observed (T, H, W) bool: the
  accumulated egocentric map after every step (`accumulator.accumulate_episodes`, compiled once
  per (T, h, w, config)), on the canvas `fit_canvas` gives the episode's trajectory.
- `fit_canvas(config, poses, stamps, source)`: config with the canvas enlarged (never shrunk, a
  multiple of 16 cells) to keep all evidence of the trajectory; a pose that would need more than
  config.max_canvas_size cells (an outlier: a pose 1 km off asked for a 47 GB canvas) is refused
  with a UserError naming the step, the pose and the cap.
- `ground_truth(scene_labels, scene_res, poses, config)` -> (T, H, W) int32 crops of the scene map.
`episode` is anything with the Episode fields (rsmp_jax.sim.episode.Episode; docs/conventions.md).
"""

import dataclasses

import jax
import numpy as np

from rsmp_jax.classes import NUM_CLASSES, VOID
from rsmp_jax.errors import UserError
from rsmp_jax.mapping.accumulator import accumulate_episodes
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.mapping.ground_truth import ground_truth_crop


def validate_episode(episode, source: str) -> None:
    depth, semantic, poses = np.asarray(episode.depth), np.asarray(episode.semantic), np.asarray(episode.poses)
    if depth.ndim != 3 or depth.shape[0] == 0:
        raise UserError(f"{source}: depth must be (T, h, w) with T >= 1, got {depth.shape}")
    steps, h, w = depth.shape
    if semantic.shape != depth.shape:
        raise UserError(f"{source}: semantic images {semantic.shape} do not match depth images {depth.shape}")
    if poses.shape != (steps, 3):
        raise UserError(f"{source}: poses must be ({steps}, 3) (one per image), got {poses.shape}")
    bad = np.flatnonzero(~np.isfinite(poses).all(axis=1))
    if bad.size:
        raise UserError(f"{source}: step {bad[0]}: pose {poses[bad[0]].tolist()} is not finite")
    stamps = np.asarray(episode.stamps)
    if stamps.shape != (steps,):
        raise UserError(f"{source}: stamps must be ({steps},), got {stamps.shape}")
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if bad.size:
        raise UserError(f"{source}: step {bad[0] + 1}: stamp {stamps[bad[0] + 1]} ns is not after "
                        f"{stamps[bad[0]]} ns (poses out of order or repeated)")
    k, t = np.asarray(episode.intrinsics, float), np.asarray(episode.cam_to_body, float)
    if k.shape != (3, 3) or not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise UserError(f"{source}: intrinsics must be a finite (3, 3) K with fx, fy > 0, got {k.tolist()}")
    if not (0 < k[0, 2] < w and 0 < k[1, 2] < h):
        raise UserError(f"{source}: principal point ({k[0, 2]}, {k[1, 2]}) lies outside the {w}x{h} images "
                        "(image does not match its CameraInfo)")
    if t.shape != (4, 4) or not np.isfinite(t).all() or not np.allclose(t[3], [0, 0, 0, 1]):
        raise UserError(f"{source}: cam_to_body must be a finite 4x4 rigid transform, got {t.tolist()}")
    bad = np.flatnonzero((semantic.reshape(steps, -1).astype(np.int64) >= NUM_CLASSES).any(axis=1)
                         | (semantic.reshape(steps, -1).astype(np.int64) < 0).any(axis=1))
    if bad.size:
        values = np.unique(semantic[bad[0]][(semantic[bad[0]] < 0) | (semantic[bad[0]] >= NUM_CLASSES)])
        raise UserError(f"{source}: step {bad[0]} (stamp {stamps[bad[0]]} ns): semantic labels {values[:5].tolist()} "
                        f"outside 0..{NUM_CLASSES - 1} (mpcat40 ids? convert them: rsmp_jax.data.mpcat40, --mpcat40)")


def _canvas_cells(config: MapConfig, distance):
    """Canvas side (cells, a multiple of 16) that keeps the evidence seen at `distance` metres from
    the first pose (+ depth_max on each side); elementwise over an array of distances."""
    return 16 * np.ceil((2 * (np.asarray(distance) + config.depth_max) / config.resolution + 2) / 16).astype(np.int64)


def fit_canvas(config: MapConfig, poses, stamps=None, source: str = "episode") -> MapConfig:
    poses = np.asarray(poses, float)
    distance = np.hypot(*(poses[:, :2] - poses[0, :2]).T)
    cells = _canvas_cells(config, distance)
    bad = np.flatnonzero(cells > config.max_canvas_size)
    if bad.size:
        t = bad[0]
        reach = (config.max_canvas_size - 2) * config.resolution / 2 - config.depth_max
        stamp = "" if stamps is None else f" (stamp {int(np.asarray(stamps)[t])} ns)"
        raise UserError(f"{source}: step {t}{stamp}: pose ({poses[t, 0]:.2f}, {poses[t, 1]:.2f}) lies "
                        f"{distance[t]:.1f} m from the first pose ({poses[0, 0]:.2f}, {poses[0, 1]:.2f}); the map "
                        f"canvas reaches {reach:.1f} m (max_canvas_size {config.max_canvas_size} cells of "
                        f"{config.resolution} m): an outlier pose? Fix the recording, or raise max_canvas_size")
    return dataclasses.replace(config, canvas_size=max(config.canvas_size, int(cells.max())))


def accumulate(episode, config: MapConfig, source: str = "episode"):
    config = fit_canvas(config, episode.poses, episode.stamps, source)
    frames = {"depth": np.asarray(episode.depth, np.float32)[None],
              "semantic": np.asarray(episode.semantic).astype(np.int32)[None],
              "pose": np.asarray(episode.poses, np.float32)[None]}
    camera = {"intrinsics": np.asarray(episode.intrinsics, np.float32)[None],
              "cam_to_body": np.asarray(episode.cam_to_body, np.float32)[None]}
    maps, observed = accumulate_episodes(frames, camera, config, NUM_CLASSES)
    return np.asarray(maps[0]), np.asarray(observed[0])


_ground_truth = jax.jit(jax.vmap(ground_truth_crop, in_axes=(None, None, 0, None)), static_argnums=(1, 3))


def ground_truth(scene_labels, scene_res: float, poses, config: MapConfig) -> np.ndarray:
    labels = np.asarray(scene_labels)
    # Pad with void (what lies outside a scene anyway) to multiples of 64 cells: few compilations.
    labels = np.pad(labels, ((0, -labels.shape[0] % 64), (0, -labels.shape[1] % 64)), constant_values=VOID)
    return np.asarray(_ground_truth(labels, float(scene_res), np.asarray(poses, np.float32), config))
