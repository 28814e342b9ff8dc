"""Slow, obvious numpy twins of the mapping pipeline: Python loops over pixels and cells.

Used by the tests (the fast jax paths must equal these) and by benchmarks/bench_mapping.py (the
speed-up is measured against them). Float64, numpy only, geometry from rsmp_jax.frames; the
same conventions and MapConfig as the jax code, written independently of it.
"""

import numpy as np

from rsmp_jax import frames
from rsmp_jax.classes import VOID
from rsmp_jax.mapping.config import MapConfig


def point_cells(depth, intrinsics, cam_to_body, config: MapConfig) -> np.ndarray:
    h, w = depth.shape
    hm, wm = config.map_shape
    k_inv = np.linalg.inv(intrinsics)
    cells = np.full(h * w, hm * wm, np.int64)
    for v in range(h):
        for u in range(w):
            d = float(depth[v, u])
            if not np.isfinite(d) or d <= 0 or d < config.depth_min or d > config.depth_max:
                continue
            p_cam = d * (k_inv @ np.array([u + 0.5, v + 0.5, 1.0]))
            p_body = cam_to_body[:3, :3] @ p_cam + cam_to_body[:3, 3]
            if not config.height_min <= p_body[2] <= config.height_max:
                continue
            r, c = np.floor(frames.body_to_ego_cell(p_body[:2], config.map_shape, config.resolution) + 0.5)
            if 0 <= r < hm and 0 <= c < wm:
                cells[v * w + u] = int(r) * wm + int(c)
    return cells


def pool_labels(cells, labels, config: MapConfig, num_classes: int):
    hm, wm = config.map_shape
    counts = np.zeros((hm * wm, num_classes))
    for cell, label in zip(cells, labels):
        if cell < hm * wm and 0 <= label < num_classes:
            counts[cell, label] += 1
    grid = np.empty_like(counts)
    for cell in range(hm * wm):
        n = counts[cell].sum()
        freq = counts[cell] / max(n, 1.0) + config.epsilon
        grid[cell] = freq / freq.sum()
    return grid.reshape(hm, wm, num_classes), (counts.sum(-1) > 0).reshape(hm, wm).astype(float)


def warp(grid, src_pose, dst_pose, dst_shape, res, fill) -> np.ndarray:
    hs, ws, k = grid.shape
    out = np.empty(tuple(dst_shape) + (k,))
    for r in range(dst_shape[0]):
        for c in range(dst_shape[1]):
            world = frames.body_to_world_2d(dst_pose, frames.ego_cell_to_body(np.array([r, c], float), dst_shape, res))
            sr, sc = frames.body_to_ego_cell(frames.world_to_body_2d(src_pose, world), (hs, ws), res)
            r0, c0 = int(np.floor(sr)), int(np.floor(sc))
            value = np.zeros(k)
            for rr, cc in ((r0, c0), (r0, c0 + 1), (r0 + 1, c0), (r0 + 1, c0 + 1)):
                weight = (1 - abs(sr - rr)) * (1 - abs(sc - cc))
                value += weight * (grid[rr, cc] if 0 <= rr < hs and 0 <= cc < ws else fill)
            out[r, c] = value
    return out


def bayes_accumulate(grids) -> np.ndarray:
    """grids (B, T, H, W, C) -> (B, T, H, W, C): plain running product, normalised each step."""
    out = np.empty(grids.shape)
    for b in range(grids.shape[0]):
        acc = np.full(grids.shape[2:], 1.0 / grids.shape[-1])
        for t in range(grids.shape[1]):
            acc = acc * np.maximum(grids[b, t], 1e-30)
            acc = acc / acc.sum(-1, keepdims=True)
            out[b, t] = acc
    return out


def accumulate_episode(frames_: dict, camera: dict, config: MapConfig, num_classes: int):
    """Same contract as `accumulator.accumulate_episode`, one episode, loops only."""
    poses = np.asarray(frames_["pose"], float)
    c = num_classes
    canvas = np.full(config.canvas_shape + (c,), 1.0 / c)
    seen_canvas = np.zeros(config.canvas_shape)
    fill = np.concatenate([np.full(c, 1.0 / c), [0.0]])
    maps, observed = [], []
    for t in range(poses.shape[0]):
        cells = point_cells(frames_["depth"][t], camera["intrinsics"], camera["cam_to_body"], config)
        grid, seen = pool_labels(cells, np.asarray(frames_["semantic"][t]).reshape(-1), config, c)
        registered = warp(np.concatenate([grid, seen[..., None]], -1), poses[t], poses[0],
                          config.canvas_shape, config.resolution, fill)
        canvas = canvas * np.maximum(registered[..., :c], 1e-30)
        canvas /= canvas.sum(-1, keepdims=True)
        seen_canvas = np.maximum(seen_canvas, registered[..., c])
        ego = warp(np.concatenate([canvas, seen_canvas[..., None]], -1), poses[0], poses[t],
                   config.map_shape, config.resolution, fill)
        seen = ego[..., c] >= config.observed_threshold
        maps.append(np.where(seen[..., None], ego[..., :c] / ego[..., :c].sum(-1, keepdims=True), 1.0 / c))
        observed.append(seen)
    return np.stack(maps), np.stack(observed)


def ground_truth_crop(scene_labels, scene_res, pose, config: MapConfig) -> np.ndarray:
    hs, ws = scene_labels.shape
    out = np.full(config.map_shape, VOID, np.int64)
    for r in range(config.map_shape[0]):
        for c in range(config.map_shape[1]):
            body = frames.ego_cell_to_body(np.array([r, c], float), config.map_shape, config.resolution)
            x, y = frames.body_to_world_2d(np.asarray(pose, float), body)
            row, col = int(np.floor(y / scene_res)), int(np.floor(x / scene_res))
            if 0 <= row < hs and 0 <= col < ws:
                out[r, c] = scene_labels[row, col]
    return out
