"""Mapping and loader throughput, measured side by side in one run.

    .venv/bin/python benchmarks/bench_mapping.py [--data data/maps/cpu] [--episodes 8] [--steps 10]

1. Accumulation: depth + semantic frames (128 x 128, the simulator's camera) + poses -> the
   accumulated 64 x 64 x 27 map after every step. The jit/vmap pipeline
   (`accumulator.accumulate_episodes`, B episodes at once) against the per-pixel / per-cell
   Python + numpy reference of the same computation (`mapping.reference.accumulate_episode`,
   on fewer steps: it needs ~1 s a step). Rate = accumulated maps per second; ratio = jax / reference.
2. Loader: `open_split(...).batches(8, ...)` over one epoch of a built dataset's train split
   (float16 + deflate shards -> float32 batches), maps per second.
Writes the table to experiments/results/bench/mapping.md.
"""

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from rsmp_jax import frames
from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.mapping import MapConfig, reference
from rsmp_jax.mapping.accumulator import accumulate_episodes


def synthetic_frames(episodes: int, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    h = w = 128
    depth = rng.uniform(0.3, 4.5, (episodes, steps, h, w)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0
    semantic = rng.integers(0, NUM_CLASSES, (episodes, steps, h, w)).astype(np.int32)
    moves = rng.normal(0, [0.15, 0.15, 0.2], (episodes, steps, 3))
    poses = (np.array([5.0, 5.0, 0.0]) + np.cumsum(moves, axis=1)).astype(np.float32)
    camera = {"intrinsics": np.tile(frames.intrinsics_from_hfov(w, h, np.pi / 2), (episodes, 1, 1)).astype(np.float32),
              "cam_to_body": np.tile(frames.camera_to_body(1.25, 0.0), (episodes, 1, 1)).astype(np.float32)}
    return {"depth": depth, "semantic": semantic, "pose": poses}, camera


def time_best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_accumulation(episodes: int, steps: int, ref_steps: int) -> list:
    config = MapConfig()
    batch, camera = synthetic_frames(episodes, steps)
    run = lambda: jax.block_until_ready(accumulate_episodes(batch, camera, config, NUM_CLASSES))
    run()  # compile
    fast = episodes * steps / time_best(run, 3)
    one = {k: v[0, :ref_steps] for k, v in batch.items()}
    cam = {k: np.asarray(v[0], np.float64) for k, v in camera.items()}
    slow_s = time_best(lambda: reference.accumulate_episode(one, cam, config, NUM_CLASSES), 1)
    slow = ref_steps / slow_s
    fast_maps, slow_maps = accumulate_episodes({k: v[:1, :ref_steps] for k, v in batch.items()},
                                               {k: v[:1] for k, v in camera.items()}, config, NUM_CLASSES)[0][0], \
        reference.accumulate_episode(one, cam, config, NUM_CLASSES)[0]
    error = float(np.abs(np.asarray(fast_maps) - slow_maps).max())
    return [("accumulation, jax jit+vmap", f"{episodes} x {steps} steps", f"{fast:.1f}", f"{fast / slow:.0f}x"),
            ("accumulation, per-cell numpy reference", f"1 x {ref_steps} steps", f"{slow:.2f}",
             f"1x (max abs diff {error:.1e})")]


def bench_loader(data) -> list:
    from rsmp_jax.data.dataset import open_split

    if data is None or not (Path(data) / "manifest.json").is_file():
        from rsmp_jax.data.build import build_dataset
        from rsmp_jax.data.plan import load_protocol

        data = tempfile.mkdtemp(prefix="bench-maps-")
        build_dataset(load_protocol("smoke"), data)
    split = open_split(str(data), "train")
    rows = []
    for epoch, label in ((0, "first epoch (decompress)"), (1, "later epoch (cached)")):
        start = time.perf_counter()
        count = sum(len(b["map"]) for b in split.batches(8, seed=0, epoch=epoch))
        rows.append((f"loader, batch 8, {label}", f"{data} train: {split.num_maps} maps",
                     f"{count / (time.perf_counter() - start):.0f}", ""))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/maps/cpu", help="built dataset for the loader (else smoke is built)")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--ref-steps", type=int, default=2)
    parser.add_argument("--out", default="experiments/results/bench/mapping.md")
    args = parser.parse_args()
    rows = bench_accumulation(args.episodes, args.steps, args.ref_steps) + bench_loader(args.data)
    lines = ["# Mapping benchmark", "",
             f"`{' '.join(['.venv/bin/python', 'benchmarks/bench_mapping.py'])}` on {platform.processor() or platform.machine()}, "
             f"{jax.device_count()} {jax.default_backend()} device(s), MapConfig defaults (64 x 64 map, 128 x 128 canvas), "
             f"128 x 128 frames; load average at the start {os.getloadavg()[0]:.1f} (shared machine).", "",
             "| what | work | maps / s | ratio |", "|---|---|---:|---:|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
