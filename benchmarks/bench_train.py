"""Training throughput (maps/s) of M0 and M5 and M5's inference latency, each with its target.

    .venv/bin/python benchmarks/bench_train.py [--steps 10] [--widths 1.0 0.25] [--out experiments/results/bench/train.md]

One jitted train step (rsmp_jax.train.step, Adam, batch 8, 64 x 64 x 27 random partial maps) per
model, compiled first, then timed over `--steps` steps, variants interleaved step by step so that
a shared machine slows them alike, each step's wall and CPU time (this process's, all threads:
the loaded machine inflates it far less) recorded; M0 also at batch 32 (a column, not a target). Host syncs: the
same M0 step run `--steps` times with its metrics fetched after every step (the old loop) and
once at the end (rsmp_jax.train.loop now), alternately. Inference: M5's jitted forward pass
(train=False), one 64 x 64 map (batch 1, warm) and batch 32. Targets (issue 12, on this 2-core
CPU): M0 at width 1 >= 16.8 maps/s (L2M's PyTorch float32), then >= 25; at width 0.25 M0 >= 120
and M5 >= 90; M5 <= 1.3x M0 per step at both widths; M5 inference <= 20 ms per map at batch 1.
"""

import argparse
import os
import platform
import sys
import time

import jax
import numpy as np

from rsmp_jax.files import write_text
from rsmp_jax.models import build_model
from rsmp_jax.train.optim import adam
from rsmp_jax.train.step import init_train_state, make_train_step

BATCH, SHAPE = 8, (64, 64, 27)
INFERENCE_BATCHES = (1, 32)


def random_batch(seed: int, batch: int = BATCH) -> dict:
    rng = np.random.default_rng(seed)
    maps = rng.dirichlet(np.full(SHAPE[-1], 0.2), size=(batch,) + SHAPE[:2]).astype(np.float32)
    observed = rng.random((batch,) + SHAPE[:2]) < 0.4
    maps[~observed] = 1.0 / SHAPE[-1]
    return {"map": maps, "labels": rng.integers(0, SHAPE[-1], (batch,) + SHAPE[:2]).astype(np.int32),
            "observed": observed}


def timed(fn):
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def train_runs(widths) -> dict:
    """(name, width, batch) -> compiled step, its state, batch and compile time."""
    runs = {}
    for width in widths:
        for name, batch_size in (("m0", BATCH), ("m5", BATCH), ("m0", 32)):
            model = build_model({"name": name, "width": width})
            opt = adam(2e-4)
            run = {"step": make_train_step(model, opt), "batch": jax.device_put(random_batch(0, batch_size)),
                   "state": init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE), "times": [], "cpu": []}
            start = time.perf_counter()
            run["state"], metrics = run["step"](run["state"], run["batch"])
            jax.block_until_ready(metrics)
            run["compile_s"] = time.perf_counter() - start
            runs[(name, width, batch_size)] = run
    return runs


def sync_runs(run, steps: int, rounds: int = 3) -> tuple[float, float]:
    """Median seconds per step with the metrics fetched every step and once per `steps` steps."""
    every, once = [], []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(steps):
            run["state"], metrics = run["step"](run["state"], run["batch"])
            jax.device_get(metrics)
        every.append((time.perf_counter() - start) / steps)
        start, pending = time.perf_counter(), []
        for _ in range(steps):
            run["state"], metrics = run["step"](run["state"], run["batch"])
            pending.append(metrics)
        jax.device_get(pending)
        once.append((time.perf_counter() - start) / steps)
    return float(np.median(every)), float(np.median(once))


def inference(widths, repeats: int) -> dict:
    """(width, batch) -> median seconds of M5's warm jitted forward pass."""
    result = {}
    for width in widths:
        model = build_model({"name": "m5", "width": width})
        params, state = model.init(jax.random.PRNGKey(0), SHAPE)
        forward = jax.jit(lambda p, s, x: model.apply(p, s, x, train=False)[0])
        for batch_size in INFERENCE_BATCHES:
            maps = jax.device_put(random_batch(1, batch_size)["map"])
            jax.block_until_ready(forward(params, state, maps))
            result[(width, batch_size)] = float(np.median([timed(lambda: forward(params, state, maps))
                                                           for _ in range(repeats)]))
    return result


def verdict(value: float, target: float, at_most: bool = False) -> str:
    met = value <= target if at_most else value >= target
    return f"{'<=' if at_most else '>='} {target:g}: {'met' if met else 'MISSED'}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--widths", type=float, nargs="+", default=[1.0, 0.25])
    parser.add_argument("--out", default="experiments/results/bench/train.md")
    args = parser.parse_args()
    load_start = os.getloadavg()[0]

    runs = train_runs(args.widths)
    for _ in range(args.steps):  # interleaved: every variant sees the same machine load
        for run in runs.values():
            start, start_cpu = time.perf_counter(), time.process_time()
            run["state"], metrics = run["step"](run["state"], run["batch"])
            jax.block_until_ready(metrics)
            run["times"].append(time.perf_counter() - start)
            run["cpu"].append(time.process_time() - start_cpu)
    sync = {width: sync_runs(runs[("m0", width, BATCH)], args.steps) for width in args.widths}
    infer = inference(args.widths, args.steps)

    median = {key: float(np.median(run["times"])) for key, run in runs.items()}
    lines = [f"# Training throughput (`benchmarks/bench_train.py {' '.join(sys.argv[1:])}`)", "",
             f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, load average "
             f"{load_start:.1f} at the start and {os.getloadavg()[0]:.1f} at the end (a shared machine: the ratios, "
             f"measured side by side, are the figures to read); jax {jax.__version__} on "
             f"{jax.devices()[0].platform}; maps {SHAPE[0]}x{SHAPE[1]}x{SHAPE[2]}, one jitted train step incl. Adam, "
             f"float32; median of {args.steps} interleaved steps. CPU s: this process's CPU time per step (all its "
             "threads), which the other work on a shared machine inflates far less than the wall time: on a loaded "
             "machine compare those.", "",
             "| model | width | batch | params | compile s | step s (median) | CPU s per step (median) | maps/s | "
             "time per map / M0 batch 8 | target |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    targets = {("m0", 1.0): (16.8, 25.0), ("m0", 0.25): (120.0,), ("m5", 0.25): (90.0,)}
    for (name, width, batch_size), run in runs.items():
        per_step, maps_s = median[(name, width, batch_size)], batch_size / median[(name, width, batch_size)]
        ratio = per_step / median[("m0", width, BATCH)] * BATCH / batch_size
        params = sum(x.size for x in jax.tree.leaves(run["state"]["params"]))
        wanted = [verdict(maps_s, t) for t in targets.get((name, width), ())] if batch_size == BATCH else ["(column)"]
        if name == "m5":
            wanted.append(f"M5/M0 {verdict(ratio, 1.3, at_most=True)}")
        lines.append(f"| {name} | {width} | {batch_size} | {params / 1e6:.2f} M | {run['compile_s']:.1f} | "
                     f"{per_step:.3f} | {np.median(run['cpu']):.3f} | {maps_s:.1f} | {ratio:.2f}x | "
                     f"{'; '.join(wanted) or '-'} |")
    lines += ["", "Host syncs (M0, batch 8): seconds per step, metrics fetched after every step (the old loop) "
              f"against once per {args.steps} steps (the loop now), alternately, median of 3 rounds.", "",
              "| width | every step s | once per window s | gain |", "|---|---|---|---|"]
    lines += [f"| {width} | {every:.3f} | {once:.3f} | {every / once:.2f}x |" for width, (every, once) in sync.items()]
    lines += ["", f"Inference: M5 forward (jit, train=False, warm), median of {args.steps} calls.", "",
              "| width | batch | ms per call | ms per map | maps/s | target |", "|---|---|---|---|---|---|"]
    for (width, batch_size), seconds in infer.items():
        target = verdict(1e3 * seconds, 20, at_most=True) if batch_size == 1 else "-"
        lines.append(f"| {width} | {batch_size} | {1e3 * seconds:.1f} | {1e3 * seconds / batch_size:.2f} | "
                     f"{batch_size / seconds:.1f} | {target} |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
