"""Per-frame latency of the streaming predictor (rsmp_jax.eval.stream), by model width.

    .venv/bin/python benchmarks/bench_stream.py [--frames 20] [--widths 0.125 0.25 0.5 1.0]

One frame = one `Stream.step`: a 128 x 128 depth + semantic image (the simulator's camera) accumulated
into the 64 x 64 map (canvas 1024 cells, the default) and the model run on it, the result fetched to
the host. Rows: no_prediction (the accumulator alone) and M5 (RSMPNet) at each width, freshly
initialised (the weights do not change the cost). Median and 90th percentile over `frames` steps
after one compiling step, whose time is shown apart. Writes experiments/results/bench/stream.md.
"""

import argparse
import os
import platform
import time

import jax
import numpy as np

from rsmp_jax import frames
from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.eval.stream import make_stream
from rsmp_jax.files import write_text
from rsmp_jax.mapping import MapConfig
from rsmp_jax.models import build_model


def drive(count: int, seed: int = 0):
    """`count` frames of a robot driving 0.1 m and turning 0.05 rad a frame, random depth and classes."""
    rng = np.random.default_rng(seed)
    k = frames.intrinsics_from_hfov(128, 128, np.pi / 2)
    for t in range(count):
        depth = rng.uniform(0.3, 4.5, (128, 128)).astype(np.float32)
        yield {"depth": depth, "semantic": rng.integers(0, NUM_CLASSES, (128, 128)), "intrinsics": k,
               "pose": np.array([5.0 + 0.1 * t, 5.0, 0.05 * t])}


def latency(model, count: int) -> tuple:
    """(first step s, median s, 90th percentile s) of `count` steps after the first."""
    params, state = model.init(jax.random.PRNGKey(0), (64, 64, NUM_CLASSES))
    stream = make_stream(model, params, state, MapConfig(canvas_size=1024))
    times, stream_state = [], None
    for frame in drive(count + 1):
        stream_state = stream_state or stream.init(frame["pose"], frames.camera_to_body(1.25, 0.0))
        start = time.perf_counter()
        stream_state, out = stream.step(stream_state, frame)
        jax.block_until_ready(out["probabilities"])
        times.append(time.perf_counter() - start)
    return times[0], float(np.median(times[1:])), float(np.percentile(times[1:], 90))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--widths", type=float, nargs="+", default=[0.125, 0.25, 0.5, 1.0])
    parser.add_argument("--out", default="experiments/results/bench/stream.md")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    models = [("no_prediction (accumulator only)", build_model({"name": "no_prediction"}))]
    models += [(f"M5, width {w:g}" + (" (shipped: cpu)" if w == 0.25 else ""), build_model({"name": "m5", "width": w}))
               for w in args.widths]
    rows = []
    for label, model in models:
        first, median, p90 = latency(model, args.frames)
        rows.append(f"| {label} | {1000 * median:.0f} | {1000 * p90:.0f} | {first:.1f} |")
        print(rows[-1], flush=True)
    lines = ["# Streaming predictor: latency per frame", "",
             f"`.venv/bin/python benchmarks/bench_stream.py --frames {args.frames}` on "
             f"{platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} device(s), "
             f"{len(os.sched_getaffinity(0))} of {os.cpu_count()} cores allowed, "
             f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; 128 x 128 frames, 64 x 64 maps, canvas 1024 cells; load "
             f"average {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end (a shared 2-core machine: "
             "times scale with the load).", "",
             "| model | median ms / frame | 90th pct ms | first frame (compiles) s |", "|---|---:|---:|---:|", *rows]
    print("\n".join(lines))
    write_text(args.out, "\n".join(lines) + "\n")  # atomic, its folder made if missing


if __name__ == "__main__":
    main()
