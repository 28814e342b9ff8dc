"""Graph layers: fast paths against the dense N x N formulas, side by side in one run.

    .venv/bin/python benchmarks/bench_graph.py [--sizes 32 64 128] [--out experiments/results/bench/graph.md]
    .venv/bin/python benchmarks/bench_graph.py --pooling [--out experiments/results/bench/graph-pooling.md]

B = 8 maps, D = 64 channels, C = 27 classes, h = w = size (N = size^2 nodes). For every op and
path: wall time (after compilation; best of 3 after a warm-up, one run at 128 x 128), XLA's memory estimate of the compiled
program (arguments + outputs + temporaries, from `memory_analysis`), its FLOP count and the
achieved fraction of a ~135 GFLOP/s float32 matmul peak (MATMUL_PEAK_GFLOPS, this 2-core CPU).
XLA's cost_analysis counts a loop body once, so blocked (scanned) paths are credited with the
FLOPs of the dense formula for the same op, the same matrix products they perform block by block.
A dense formula is skipped (not run, not compiled for memory) where its N x N matrices would not
fit DENSE_LIMIT_BYTES. "fwd+bwd" rows take the gradient with respect to a_obj and v.

--pooling measures the pooling modes of M_p instead (rsmp_jax.graph.pooling.MODES): M_p pooled by
each mode from one 64 x 64 partial map (60 % of the cells observed, the rest uniform) to each
block size, then semantic_propagate and relation_bce fwd+bwd on the path that mode selects
(class-pooled for hard rows, else the automatic dense / blocked one), and one M5 training
step (value_and_grad of the loss, width 0.25, B = 8, 64 x 64 maps) per mode.
"""

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from rsmp_jax.files import write_text
from rsmp_jax.graph.dense import (manhattan_adjacency, relation_bce_dense, semantic_propagate_dense,
                                  spatial_propagate_dense)
from rsmp_jax.graph.pooling import HARD_ROWS, MODES, pool_map
from rsmp_jax.graph.propagate import fused_attention, semantic_propagate, spatial_propagate
from rsmp_jax.graph.relation import relation_bce
from rsmp_jax.models import build_model

B, D, C = 8, 64, 27
MATMUL_PEAK_GFLOPS = 135.0
DENSE_LIMIT_BYTES = 6 * 2 ** 30
BLOCK = 256
PRECOMPUTED = "dense, precomputed kernel"
N_BY_N_PATHS = ("dense", "dot_product_attention", PRECOMPUTED)  # these form (B, N, N) or (N, N) matrices


def make_inputs(size, seed=0):
    rng = np.random.default_rng(seed)
    logits = rng.normal(size=(B, size, size, C)) * 2
    soft = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    labels = rng.integers(0, C, (B, size, size))
    hard = np.eye(C)[labels] * (rng.uniform(size=(B, size, size, 1)) < 0.6)
    a_obj = rng.normal(size=(B, C, C))
    v = rng.normal(size=(B, size, size, D))
    f = lambda a: jnp.asarray(a, jnp.float32)
    return {"soft": f(soft), "hard": f(hard), "a_obj": f(a_obj), "v": f(v),
            "labels": jnp.asarray(labels, jnp.int32)}


def sum_grad(fn):
    """fn(m, a, v_or_labels) -> gradient of sum(fn) w.r.t. a (and v where it is an array of floats)."""
    return jax.grad(lambda m, a, x: jnp.sum(fn(m, a, x)), argnums=(1, 2))


def dot_product(m, a, v):
    """semantic propagation through jax.nn.dot_product_attention (the fused path of GPU/TPU)."""
    b, h, w, c = m.shape
    keys = m.reshape(b, h * w, c)
    return fused_attention(keys @ a, keys, v.reshape(b, h * w, -1)).reshape(v.shape)


def cases(x):
    """(op, path, fn, args, scanned?) per measured row."""
    sp, se, rb = spatial_propagate, semantic_propagate, relation_bce
    soft, hard, a, v, lab = x["soft"], x["hard"], x["a_obj"], x["v"], x["labels"]
    rbce_grad = lambda fn: jax.grad(fn, argnums=1)
    return [
        ("spatial_propagate", "separable", lambda v: sp(v), (v,), False),
        ("spatial_propagate", "dense", lambda v: spatial_propagate_dense(v), (v,), False),
        ("spatial_propagate", PRECOMPUTED, kernel_matmul, (precomputed_kernel(v.shape[1]), v), False),
        ("semantic_propagate (soft M_p)", f"blocked {BLOCK}", lambda m, a, v: se(m, a, v, block=BLOCK), (soft, a, v), True),
        ("semantic_propagate (soft M_p)", "dot_product_attention", dot_product, (soft, a, v), False),
        ("semantic_propagate (soft M_p)", "dense", semantic_propagate_dense, (soft, a, v), False),
        ("semantic_propagate (hard M_p)", "class-pooled", lambda m, a, v: se(m, a, v, hard="zero"), (hard, a, v), False),
        ("semantic_propagate (hard M_p)", "dense", semantic_propagate_dense, (hard, a, v), False),
        ("semantic_propagate fwd+bwd (soft)", f"blocked {BLOCK}", sum_grad(lambda m, a, v: se(m, a, v, block=BLOCK)), (soft, a, v), True),
        ("semantic_propagate fwd+bwd (soft)", "dense", sum_grad(semantic_propagate_dense), (soft, a, v), False),
        ("relation_bce (soft M_p)", f"blocked {BLOCK}", lambda m, a, l: rb(m, a, l, block=BLOCK), (soft, a, lab), True),
        ("relation_bce (soft M_p)", "dense", relation_bce_dense, (soft, a, lab), False),
        ("relation_bce (hard M_p)", "class counts", lambda m, a, l: rb(m, a, l, hard="zero"), (hard, a, lab), False),
        ("relation_bce (hard M_p)", "dense", relation_bce_dense, (hard, a, lab), False),
        ("relation_bce fwd+bwd (soft)", f"blocked {BLOCK}", rbce_grad(lambda m, a, l: rb(m, a, l, block=BLOCK)), (soft, a, lab), True),
        ("relation_bce fwd+bwd (soft)", "dense", rbce_grad(relation_bce_dense), (soft, a, lab), False),
    ]


def precomputed_kernel(size):
    """The (N, N) row-softmax Manhattan kernel, computed once outside the timed program (the fairest
    dense baseline for spatial_propagate: one plain matmul); None where it would not fit."""
    if dense_bytes(size) > DENSE_LIMIT_BYTES:
        return None
    return jax.nn.softmax(manhattan_adjacency(size, size), axis=-1)


def kernel_matmul(kernel, v):
    return (kernel @ v.reshape(v.shape[0], -1, v.shape[-1])).reshape(v.shape)


def dense_bytes(size):
    n = size * size
    return 3 * B * n * n * 4  # logits, probabilities and one more N x N temporary


def measure(fn, args, repeats):
    compiled = jax.jit(fn).lower(*args).compile()
    mem = compiled.memory_analysis()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    best = float("inf")
    for _ in range(repeats + 1 if repeats > 1 else 1):  # several: the first call only warms up
        start = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - start)
    peak = mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes
    return best, peak, float(cost.get("flops", 0.0))


def dense_flops(fn, args):
    """cost_analysis FLOPs of a dense formula, compiled but never run (so also where it cannot fit)."""
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    return float((cost[0] if isinstance(cost, (list, tuple)) else cost).get("flops", 0.0))


def run(sizes, ops=None):
    """Rows for every case (or those whose op starts with one of `ops`)."""
    chosen = lambda table: [case for case in table if not ops or case[0].startswith(tuple(ops))]
    rows = []
    total = sum(len(chosen(cases(make_inputs(4)))) for _ in sizes)
    with tqdm(total=total, desc="bench_graph", file=sys.stderr) as bar:
        for size in sizes:
            x = make_inputs(size)
            table = chosen(cases(x))
            dense_of = {op: (fn, args) for op, path, fn, args, _ in table if path == "dense"}
            dense_time = {}
            for op, path, fn, args, loop in table:
                bar.set_postfix_str(f"{size}x{size} {op} {path}")
                row = {"size": size, "op": op, "path": path}
                if path in N_BY_N_PATHS and dense_bytes(size) > DENSE_LIMIT_BYTES:
                    row["note"] = f"skipped: N x N needs ~{dense_bytes(size) / 2 ** 30:.0f} GB"
                    rows.append(row)
                    bar.update()
                    continue
                repeats = 3 if size <= 64 else 1
                seconds, peak, flops = measure(fn, args, repeats)
                if loop:  # scanned: credit the dense formula's FLOPs
                    flops = dense_flops(*dense_of[op])
                row.update(ms=1e3 * seconds, peak_mb=peak / 2 ** 20, gflop=flops / 1e9,
                           peak_frac=flops / seconds / 1e9 / MATMUL_PEAK_GFLOPS)
                if path in ("dense", PRECOMPUTED):
                    dense_time[op, path] = seconds
                rows.append(row)
                bar.update()
            for row in rows:
                for path, key in (("dense", "speedup"), (PRECOMPUTED, "vs_precomputed")):
                    if row["size"] == size and "ms" in row and (row["op"], path) in dense_time:
                        row[key] = dense_time[row["op"], path] / (row["ms"] / 1e3)
    return rows


def format_table(rows):
    lines = ["| map | op | path | time (ms) | peak mem (MB) | GFLOP | % of 135 GFLOP/s | x vs dense "
             "| x vs precomputed dense |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if "ms" not in r:
            lines.append(f"| {r['size']}x{r['size']} | {r['op']} | {r['path']} | {r['note']} | | | | | |")
            continue
        speed, pre = (f"{r[key]:.1f}" if key in r else "-" for key in ("speedup", "vs_precomputed"))
        lines.append(f"| {r['size']}x{r['size']} | {r['op']} | {r['path']} | {r['ms']:.2f} | {r['peak_mb']:.1f} | "
                     f"{r['gflop']:.3f} | {100 * r['peak_frac']:.1f} | {speed} | {pre} |")
    return "\n".join(lines)


def partial_map(size=64, seed=0):
    """(B, size, size, C) probabilities: the left 60 % of the columns observed (peaked at a random
    class), the rest uniform; labels (B, size, size)."""
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, C, (B, size, size))
    maps = 0.9 * np.eye(C)[labels] + 0.1 / C
    maps[:, :, int(0.6 * size):] = 1.0 / C
    return jnp.asarray(maps, jnp.float32), jnp.asarray(labels, jnp.int32)


def pooling_rows(sizes):
    """Per pooling mode and block size: pool_map, then semantic_propagate and relation_bce fwd+bwd
    on the path the mode selects; then one M5 training step per mode."""
    fine, labels = partial_map()
    rng = np.random.default_rng(1)
    a = jnp.asarray(rng.normal(size=(B, C, C)), jnp.float32)
    rows = []
    with tqdm(total=len(MODES) * (3 * len(sizes) + 1), desc="bench_graph --pooling", file=sys.stderr) as bar:
        for mode in MODES:
            hard = HARD_ROWS[mode]
            for size in sizes:
                v = jnp.asarray(rng.normal(size=(B, size, size, D)), jnp.float32)
                lab = labels[:, ::64 // size, ::64 // size]
                m = pool_map(fine, (size, size), mode)
                path = "class-pooled" if hard else ("dense" if size * size <= 1024 else f"blocked {BLOCK}")
                for op, fn, args in (
                        ("pool_map", lambda f: pool_map(f, (size, size), mode), (fine,)),
                        ("semantic_propagate fwd+bwd", sum_grad(lambda m, a, v: semantic_propagate(m, a, v, hard=hard)), (m, a, v)),
                        ("relation_bce fwd+bwd", jax.grad(lambda m, a, l: relation_bce(m, a, l, hard=hard), argnums=1), (m, a, lab))):
                    bar.set_postfix_str(f"{mode} {size}x{size} {op}")
                    seconds, peak, _ = measure(fn, args, 3 if size <= 64 else 1)
                    rows.append({"mode": mode, "size": size, "op": op, "path": "-" if op == "pool_map" else path,
                                 "ms": 1e3 * seconds, "peak_mb": peak / 2 ** 20})
                    bar.update()
            bar.set_postfix_str(f"{mode} M5 step")
            model = build_model({"name": "m5", "width": 0.25, "pooling": mode})
            params, state = model.init(jax.random.key(0), (64, 64, C))
            batch = {"map": fine, "labels": labels, "observed": jnp.zeros(labels.shape, bool)}
            step = jax.value_and_grad(lambda p, s, b: model.loss(p, s, b, train=True), has_aux=True)
            seconds, peak, _ = measure(step, (params, state, batch), 3)
            rows.append({"mode": mode, "size": 64, "op": "M5 loss fwd+bwd (width 0.25)", "path": "as above",
                         "ms": 1e3 * seconds, "peak_mb": peak / 2 ** 20})
            bar.update()
    return rows


def format_pooling_table(rows):
    lines = ["| pooling | M_p size | op | path | time (ms) | peak mem (MB) |", "|---|---|---|---|---:|---:|"]
    lines += [f"| {r['mode']} | {r['size']}x{r['size']} | {r['op']} | {r['path']} | {r['ms']:.2f} | {r['peak_mb']:.1f} |"
              for r in rows]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=None,
                        help="map sizes (default 32 64 128; with --pooling, block sizes dividing 64: 8 32 64)")
    parser.add_argument("--pooling", action="store_true", help="measure the pooling modes of M_p instead")
    parser.add_argument("--ops", nargs="+", help="only the ops starting with these names")
    parser.add_argument("--out", default=None,
                        help="default experiments/results/bench/graph.md (graph-pooling.md with --pooling)")
    args = parser.parse_args(argv)
    out = args.out or f"experiments/results/bench/graph{'-pooling' if args.pooling else ''}.md"
    header = (f"# bench_graph: B={B}, D={D}, C={C}, float32, {jax.devices()[0].platform} "
              f"({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end); "
              f"`.venv/bin/python benchmarks/bench_graph.py {' '.join(sys.argv[1:])}`\n\n"
              "Target (issue 12): spatial_propagate separable >= 20x the precomputed dense kernel matmul at 64x64.\n"
              "Peak memory is XLA's estimate for the compiled program (arguments + outputs + temporaries).\n"
              "semantic_propagate's automatic path (block=None) is the dense row up to 1024 nodes on CPU, else blocked 256.\n"
              + ("Time: best of 3 runs after a warm-up.\n\n" if args.pooling else
                 "Time: best of 3 runs after a warm-up at 32x32 and 64x64, one run at 128x128.\n\n"))
    if args.pooling:
        text = header + format_pooling_table(pooling_rows(args.sizes or [8, 32, 64])) + "\n"
    else:
        text = header + format_table(run(args.sizes or [32, 64, 128], args.ops)) + "\n"
    print(text)
    write_text(out, text)


if __name__ == "__main__":
    main()
