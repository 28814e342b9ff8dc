"""Training throughput (maps/s) of M0 and M5 at the paper's and the cpu protocol's widths.

    .venv/bin/python benchmarks/bench_train.py [--steps 10] [--widths 1.0 0.25] [--out experiments/results/bench/train.md]

One jitted train step (rsmp_jax.train.step, Adam, batch 8, 64 x 64 x 27 random partial maps) per
model, compiled first, then timed over `--steps` steps, variants interleaved step by step so that
a shared machine slows them alike. Targets (issue 3): M5 at most 1.5x M0 per step; M0 at the
paper's widths at least 10 maps/s on a 2-core CPU.
"""

import argparse
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np

from rsmp_jax.models import build_model
from rsmp_jax.train.optim import adam
from rsmp_jax.train.step import init_train_state, make_train_step

BATCH, SHAPE = 8, (64, 64, 27)


def random_batch(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    maps = rng.dirichlet(np.full(SHAPE[-1], 0.2), size=(BATCH,) + SHAPE[:2]).astype(np.float32)
    observed = rng.random((BATCH,) + SHAPE[:2]) < 0.4
    maps[~observed] = 1.0 / SHAPE[-1]
    return {"map": maps, "labels": rng.integers(0, SHAPE[-1], (BATCH,) + SHAPE[:2]).astype(np.int32),
            "observed": observed}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--widths", type=float, nargs="+", default=[1.0, 0.25])
    parser.add_argument("--out", default="experiments/results/bench/train.md")
    args = parser.parse_args()

    batch = jax.device_put(random_batch(0))
    runs = {}
    for width in args.widths:
        for name in ("m0", "m5"):
            model = build_model({"name": name, "width": width})
            opt = adam(2e-4)
            state = init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE)
            step = make_train_step(model, opt)
            t0 = time.perf_counter()
            state, metrics = step(state, batch)
            jax.block_until_ready(metrics)
            runs[(name, width)] = {"step": step, "state": state, "compile_s": time.perf_counter() - t0, "times": []}
    for _ in range(args.steps):  # interleaved: every variant sees the same machine load
        for run in runs.values():
            t0 = time.perf_counter()
            run["state"], metrics = run["step"](run["state"], batch)
            jax.block_until_ready(metrics)
            run["times"].append(time.perf_counter() - t0)

    lines = [f"# Training throughput (benchmarks/bench_train.py --steps {args.steps})", "",
             f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores (load average "
             f"{os.getloadavg()[0]:.1f} at the end of the run), jax {jax.__version__} on {jax.devices()[0].platform}; batch {BATCH}, "
             f"maps {SHAPE[0]}x{SHAPE[1]}x{SHAPE[2]}, one jitted train step incl. Adam; median of {args.steps} steps.", "",
             "| model | width | params | compile s | step s (median) | maps/s | step / M0 step |", "|---|---|---|---|---|---|---|"]
    for (name, width), run in runs.items():
        median = float(np.median(run["times"]))
        m0 = float(np.median(runs[("m0", width)]["times"]))
        params = sum(x.size for x in jax.tree.leaves(run["state"]["params"]))
        lines.append(f"| {name} | {width} | {params / 1e6:.2f} M | {run['compile_s']:.1f} | {median:.3f} "
                     f"| {BATCH / median:.1f} | {median / m0:.2f}x |")
    lines += ["", "Targets: M5 <= 1.5x M0 per step; M0 at width 1.0 >= 10 maps/s on 2 cores."]
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)


if __name__ == "__main__":
    main()
