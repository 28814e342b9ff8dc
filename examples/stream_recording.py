"""A robot's loop: feed a recording's frames one at a time to the map predictor, print each frame's latency.

    .venv/bin/python examples/stream_recording.py REC.mcap [--run-dir RUN] [--out last.png]

Reads the frames with rsmp_jax.data.mcap_io.iter_frames (default topics; docs/recording.md), runs
rsmp_jax.eval.stream (the shipped model, or --run-dir) on each, as a robot's callback would, and draws
the last frame's input, prediction and observed cells to --out. On a robot, replace the file by your
sensor callbacks: build one frame dict per synchronised depth + semantic image and pose.
"""

import argparse
import time

import numpy as np

from rsmp_jax.data.mcap_io import iter_frames
from rsmp_jax.eval.figures import save_panels
from rsmp_jax.eval.stream import open_stream


def run(recording, run_dir=None, out="last.png") -> list:
    """-> the per-frame latencies in seconds (the first includes the compilation)."""
    stream = open_stream(run_dir)
    state, latencies = None, []
    for t, frame in enumerate(iter_frames(recording)):
        if state is None:
            state = stream.init(frame["pose"], frame["cam_to_body"])
        start = time.perf_counter()
        state, maps = stream.step(state, frame)
        observed = np.asarray(maps["observed"])  # fetching the result waits for it
        latencies.append(time.perf_counter() - start)
        print(f"frame {t}: {1000 * latencies[-1]:7.1f} ms, {observed.sum()} cells observed, map corner at "
              f"({maps['origin'][0]:.2f}, {maps['origin'][1]:.2f}) m in the world")
    save_panels(out, np.asarray(maps["map"])[None], np.asarray(maps["prediction"])[None], observed=observed[None])
    steady = latencies[1:] or latencies
    print(f"{len(latencies)} frames; first (compiling) {latencies[0]:.1f} s, then median "
          f"{1000 * np.median(steady):.1f} ms a frame; wrote {out}")
    return latencies


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording")
    parser.add_argument("--run-dir", default=None, help="a run directory or shipped-model folder (default: the shipped model)")
    parser.add_argument("--out", default="last.png")
    args = parser.parse_args()
    run(args.recording, args.run_dir, args.out)
