"""Step cost of the relationship variants of issue 31 against M0, measured side by side in one run.

    XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" taskset -c 0 \
        .venv/bin/python benchmarks/bench_relation_variants.py [--steps 10] [--width 0.5] \
        [--out experiments/results/bench/relation-variants.md]

One jitted train step (Adam, batch 8, 64 x 64 x 27 random partial maps, bench_train's batch) per
variant of experiments/map_prediction.py, compiled first, then timed over `--steps` steps interleaved
step by step (a shared machine slows them alike); wall and CPU seconds a step (median) and each
one's ratio to M0's. The issue's goal: at most 1.5x M0's step at width 0.5. Single-threaded and
pinned to one core, as the training lanes run (docs/training.md).
"""

import argparse
import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "experiments"))

from bench_train import BATCH, SHAPE, random_batch  # noqa: E402
from map_prediction import VARIANTS  # noqa: E402

from rsmp_jax.files import write_text  # noqa: E402
from rsmp_jax.models import build_model  # noqa: E402
from rsmp_jax.train.optim import adam  # noqa: E402
from rsmp_jax.train.step import init_train_state, make_train_step  # noqa: E402

ROWS = ("m0", "m0_heads", "m5", "m5_belief_hard", "m5_belief_soft", "m5_belief_soft_stop", "m0_affinity", "m5_affinity")
GOAL = 1.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--width", type=float, default=0.5)
    parser.add_argument("--variants", nargs="+", default=list(ROWS))
    parser.add_argument("--out", default="experiments/results/bench/relation-variants.md")
    args = parser.parse_args()
    load_start = os.getloadavg()[0]
    batch = jax.device_put(random_batch(0))
    runs = {}
    for name in args.variants:
        model = build_model({**VARIANTS[name], "num_classes": SHAPE[-1], "width": args.width})
        opt = adam(2e-3)
        step = make_train_step(model, opt)
        state = init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE)
        start = time.perf_counter()
        state, metrics = step(state, batch)
        jax.block_until_ready(metrics)
        runs[name] = {"step": step, "state": state, "compile_s": time.perf_counter() - start, "wall": [], "cpu": []}
        print(f"{name}: compiled in {runs[name]['compile_s']:.0f} s", flush=True)
    for _ in range(args.steps):
        for run in runs.values():
            start, start_cpu = time.perf_counter(), time.process_time()
            run["state"], metrics = run["step"](run["state"], batch)
            jax.block_until_ready(metrics)
            run["wall"].append(time.perf_counter() - start)
            run["cpu"].append(time.process_time() - start_cpu)
    med = {name: (float(np.median(r["wall"])), float(np.median(r["cpu"]))) for name, r in runs.items()}
    base = med.get("m0", next(iter(med.values())))
    lines = [f"# Step cost of the relationship variants (`benchmarks/bench_relation_variants.py {' '.join(sys.argv[1:])}`)",
             "", f"{os.cpu_count()} CPU cores, load average {load_start:.1f} at the start and {os.getloadavg()[0]:.1f} "
             f"at the end; XLA_FLAGS={os.environ.get('XLA_FLAGS', '(unset)')!r}; jax {jax.__version__}; width "
             f"{args.width}, batch {BATCH}, maps {SHAPE[0]}x{SHAPE[1]}x{SHAPE[2]}, one jitted train step incl. Adam; "
             f"median of {args.steps} interleaved steps. Goal (issue 31): <= {GOAL}x M0's step.", "",
             "| variant | compile s | wall s / step | CPU s / step | CPU vs m0 | goal |", "|---|---:|---:|---:|---:|---|"]
    for name, (wall, cpu) in med.items():
        ratio = cpu / base[1]
        lines.append(f"| {name} | {runs[name]['compile_s']:.0f} | {wall:.3f} | {cpu:.3f} | {ratio:.2f}x | "
                     f"{'met' if ratio <= GOAL else 'MISSED'} |")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
