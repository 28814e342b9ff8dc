"""Per-layer profile of the M0 train step (L2M's ResNetUNet): where the time of one step goes.

    .venv/bin/python benchmarks/bench_layers.py [--widths 1.0 0.25] [--repeats 2] [--out experiments/results/bench/layers.md]

Batch 8, 64 x 64 x 27 input. For every convolution shape of the UNet (`conv_shapes`, checked
against the model's parameter count): forward and forward + backward time (gradients for input
and kernel; the kernel only where the input is the network's) of rsmp_jax.nn.layers.conv2d in float32 and, for comparison, the same convolution in
bfloat16; XLA's FLOP count (cost_analysis of the compiled program), achieved GFLOP/s and the
percentage of the float32 matmul peak measured in the same run (a 2048^3 matmul, float32 and
bfloat16). Then the other candidates of the step: batch norm (train mode) at every conv output
shape, the decoder's concatenations and x2 bilinear resizes, Adam on the full parameter tree, and
the whole jitted train step, so the table's sum can be held against the step. Times are the best of
`--repeats` runs after a warm-up; on a shared machine read the ratios, not the absolute figures.

Then the whole step op by op (`--trace-steps` steps under jax.profiler, into a temporary directory
deleted afterwards): every operation XLA runs, its shortest time over the traced steps, matched to
the compiled program's HLO for its shape and source op; the table lists the most expensive ones
and how much time the many small ones (< 0.1 ms: Adam and the norms leaf by leaf, scalar adds)
take together.
"""

import argparse
import collections
import glob
import gzip
import json
import os
import platform
import re
import sys
import tempfile
import time

import jax
import jax.numpy as jnp

from rsmp_jax.files import write_text
from rsmp_jax.models import build_model
from rsmp_jax.nn.layers import conv2d
from rsmp_jax.nn.norm import batch_norm
from rsmp_jax.nn.resize import resize_bilinear
from rsmp_jax.nn.resnet import scaled
from rsmp_jax.train.optim import adam, apply_updates
from rsmp_jax.train.step import init_train_state, make_train_step

sys.path.insert(0, os.path.dirname(__file__))
from bench_train import BATCH, SHAPE, random_batch  # noqa: E402


def conv_shapes(width: float) -> list[tuple]:
    """(name, input hw, C_in, C_out, kernel, stride, count) of every convolution of the UNet."""
    c = lambda n: scaled(n, width)
    k = SHAPE[-1]
    rows = [("layer0 stem 7x7/2", 64, k, c(64), 7, 2, 1), ("layer1 3x3", 16, c(64), c(64), 3, 1, 4)]
    for name, hw, cin, cout in (("layer2", 16, 64, 128), ("layer3", 8, 128, 256), ("layer4", 4, 256, 512)):
        rows += [(f"{name} 3x3/2", hw, c(cin), c(cout), 3, 2, 1), (f"{name} down 1x1/2", hw, c(cin), c(cout), 1, 2, 1),
                 (f"{name} 3x3", hw // 2, c(cout), c(cout), 3, 1, 3)]
    rows += [(f"lat{i} 1x1", hw, c(ch), c(ch), 1, 1, 1)
             for i, (hw, ch) in enumerate(((32, 64), (16, 64), (8, 128), (4, 256), (2, 512)))]
    rows += [("up3 3x3", 4, c(512) + c(256), c(512), 3, 1, 1), ("up2 3x3", 8, c(512) + c(128), c(256), 3, 1, 1),
             ("up1 3x3", 16, c(256) + c(64), c(256), 3, 1, 1), ("up0 3x3", 32, c(256) + c(64), c(128), 3, 1, 1),
             ("orig0 3x3", 64, k, c(64), 3, 1, 1), ("orig1 3x3", 64, c(64), c(64), 3, 1, 1),
             ("full 3x3", 64, c(128) + c(64), c(64), 3, 1, 1), ("head 1x1", 64, c(64), k, 1, 1, 1)]
    return rows


def best_time(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


def compiled(fn, *args):
    """(compiled fn, XLA's FLOP count)."""
    exe = jax.jit(fn).lower(*args).compile()
    cost = exe.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return exe, float(cost.get("flops", 0.0))


def fwd_bwd(fn, wrt_input: bool):
    """fn(x, p) -> y  =>  (x, p, g) -> vjp of y with cotangent g w.r.t. p (and x if wrt_input)."""
    if wrt_input:
        return lambda x, p, g: jax.vjp(fn, x, p)[1](g)
    return lambda x, p, g: jax.vjp(lambda p: fn(x, p), p)[1](g)


def measure(fn, x, p, repeats, wrt_input: bool = True):
    """-> fwd s, fwd+bwd s, fwd+bwd FLOPs of fn(x, p)."""
    fwd, _ = compiled(fn, x, p)
    out = jax.eval_shape(fn, x, p)
    g = jnp.ones(out.shape, out.dtype)
    both, flops = compiled(fwd_bwd(fn, wrt_input), x, p, g)
    return best_time(fwd, (x, p), repeats), best_time(both, (x, p, g), repeats), flops


def matmul_peaks(repeats) -> dict:
    peaks = {}
    for dtype in (jnp.float32, jnp.bfloat16):
        a = jax.random.normal(jax.random.key(0), (2048, 2048), dtype)
        fn = jax.jit(lambda a: jnp.matmul(a, a, preferred_element_type=jnp.float32))
        peaks[jnp.dtype(dtype).name] = 2 * 2048 ** 3 / best_time(fn, (a,), repeats) / 1e9
    return peaks


SMALL_OP_MS = 0.1
TOP_OPS = 20


def op_kind(name: str, hlo_line: str) -> str:
    source = re.search(r'op_name="([^"]*)"', hlo_line)
    source = source.group(1) if source else ""
    backward = "transpose(" in source
    if "conv_general_dilated" in source or " convolution(" in hlo_line:
        return "conv " + ("backward" if backward else "forward")
    if "dot_general" in source:
        return "matmul " + ("backward" if backward else "forward")
    if name.startswith("copy") or "transpose" in name:
        return "copy / transpose"
    return "elementwise / reduction / other"


def op_profile(step, state, batch, steps: int) -> tuple[list[str], object]:
    """Per-op rows of the whole step (shortest time of each op over `steps` traced steps); -> (rows, state)."""
    hlo = step.as_text()
    defining = {}
    for line in hlo.splitlines():
        match = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = (.*)", line)
        if match and match.group(1) not in defining:
            defining[match.group(1)] = match.group(2)
    with tempfile.TemporaryDirectory() as trace_dir:
        jax.profiler.start_trace(trace_dir, create_perfetto_trace=True)
        for _ in range(steps):
            state, metrics = step(state, batch)
            jax.block_until_ready(metrics)
        jax.profiler.stop_trace()
        with gzip.open(glob.glob(os.path.join(trace_dir, "**", "*.trace.json.gz"), recursive=True)[0]) as f:
            events = json.load(f)["traceEvents"]
    times = collections.defaultdict(list)
    for event in events:
        if event.get("ph") == "X" and event["name"] in defining:
            times[event["name"]].append(event["dur"] / 1e3)
    shortest = {name: min(ms) for name, ms in times.items()}
    kinds = collections.Counter()
    for name, ms in shortest.items():
        kinds[op_kind(name, defining[name])] += ms
    small = [ms for ms in shortest.values() if ms < SMALL_OP_MS]
    rows = [f"{len(shortest)} ops per step; the sum of their shortest times is {sum(shortest.values()):.1f} ms; "
            f"{len(small)} of them take < {SMALL_OP_MS} ms each, {sum(small):.1f} ms together. By kind: "
            + ", ".join(f"{kind} {ms:.1f} ms" for kind, ms in kinds.most_common()) + ".", "",
            "| op (XLA) | kind | output shape | source | shortest ms |", "|---|---|---|---|---:|"]
    for name, ms in sorted(shortest.items(), key=lambda item: -item[1])[:TOP_OPS]:
        line = defining[name]
        source = re.search(r'op_name="([^"]*)"', line)
        rows.append(f"| {name} | {op_kind(name, line)} | {re.match(r'[(]?([a-z0-9]+[[][0-9,]*[]])', line).group(1)} | "
                    f"{source.group(1).split('/', 1)[-1] if source else '-'} | {ms:.2f} |")
    return rows, state


def profile(width: float, repeats: int, peak: float, trace_steps: int) -> tuple[list[str], list[str]]:
    """Table rows for one width and the per-op profile of its whole step."""
    key = jax.random.key(1)
    rows, total = [], 0.0
    model = build_model({"name": "m0", "width": width})
    opt = adam(2e-4)
    state = init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE)
    batch = jax.device_put(random_batch(0))
    step, step_flops = compiled(make_train_step(model, opt), state, batch)
    share = lambda flops, count: f"{100 * count * flops / step_flops:.1f}"
    kernels = sum(leaf.size for path, leaf in jax.tree.leaves_with_path(state["params"])
                  if jax.tree_util.keystr(path).endswith("['w']"))
    listed = sum(n * k * k * cin * cout for _, _, cin, cout, k, _, n in conv_shapes(width))
    if kernels != listed:
        raise RuntimeError(f"conv_shapes({width}) lists {listed} kernel weights, the model has {kernels}")
    bn = batch_norm()
    bn_fn = lambda x, p: bn.apply(p, {"mean": jnp.zeros(x.shape[-1]), "var": jnp.ones(x.shape[-1])}, x, train=True)[0]
    bn_done = set()
    for name, hw, cin, cout, k, stride, count in conv_shapes(width):
        layer = conv2d(cout, k, stride, (k - 1) // 2)
        out_shape, params = layer.init(key, (hw, hw, cin))
        x = jax.random.normal(key, (BATCH, hw, hw, cin))
        takes_input = (hw, cin) == SHAPE[1:]  # the stem and orig0: no gradient for the network input
        fwd, both, flops = measure(lambda x, p: layer.apply(p, x), x, params, repeats, not takes_input)
        as_bf16 = lambda x, p: layer.apply(jax.tree.map(lambda a: a.astype(jnp.bfloat16), p), x.astype(jnp.bfloat16))
        _, both16, _ = measure(as_bf16, x, params, repeats, not takes_input)
        total += count * both
        rows.append(f"| {width} | conv {name} | {BATCH}x{hw}x{hw}x{cin} -> {cout} | {count} | {1e3 * fwd:.1f} | "
                    f"{1e3 * both:.1f} | {1e3 * count * both:.1f} | {flops / 1e9:.3f} | {share(flops, count)} | "
                    f"{flops / both / 1e9:.0f} | "
                    f"{100 * flops / both / 1e9 / peak:.0f} | {both / both16:.2f} |")
        if name != "head 1x1":  # every other conv is followed by a batch norm
            shape = (BATCH, *out_shape)
            if shape not in bn_done:
                bn_done.add(shape)
                bn_params = {"scale": jnp.ones(shape[-1]), "bias": jnp.zeros(shape[-1])}
                bfwd, bboth, bflops = measure(bn_fn, jax.random.normal(key, shape), bn_params, repeats)
                n_bn = sum(n for other, h, _, co, _, s, n in conv_shapes(width)
                           if (BATCH, h // s, h // s, co) == shape and other != "head 1x1")
                total += n_bn * bboth
                rows.append(f"| {width} | batch norm | {'x'.join(map(str, shape))} | {n_bn} | {1e3 * bfwd:.1f} | "
                            f"{1e3 * bboth:.1f} | {1e3 * n_bn * bboth:.1f} | {bflops / 1e9:.3f} | {share(bflops, n_bn)} | - | - | - |")
    c = lambda n: scaled(n, width)
    for name, hw, low, lateral in (("up3", 2, c(512), c(256)), ("up2", 4, c(512), c(128)), ("up1", 8, c(256), c(64)),
                                   ("up0", 16, c(256), c(64)), ("full", 32, c(128), c(64))):
        y = jax.random.normal(key, (BATCH, hw, hw, low))
        z = jax.random.normal(key, (BATCH, 2 * hw, 2 * hw, lateral))
        for what, fn, args in (("resize x2", lambda y, z: resize_bilinear(y, (2 * hw, 2 * hw)), (y, z)),
                               ("concat", lambda a, b: jnp.concatenate([a, b], -1),
                                (resize_bilinear(y, (2 * hw, 2 * hw)), z))):
            fwd, both, flops = measure(fn, *args, repeats)
            total += both
            rows.append(f"| {width} | {what} ({name}) | {'x'.join(map(str, args[0].shape))} | 1 | {1e3 * fwd:.1f} | "
                        f"{1e3 * both:.1f} | {1e3 * both:.1f} | {flops / 1e9:.3f} | {share(flops, 1)} | - | - | - |")

    def adam_update(params, opt_state, grads):
        updates, opt_state = opt.update(grads, opt_state, params)
        return apply_updates(params, updates), opt_state

    adam_step = jax.jit(adam_update)
    adam_s = best_time(adam_step, (state["params"], state["opt"], state["params"]), repeats)
    total += adam_s
    n_params = sum(x.size for x in jax.tree.leaves(state["params"]))
    rows.append(f"| {width} | Adam update | {n_params:,} params | 1 | - | {1e3 * adam_s:.1f} | {1e3 * adam_s:.1f} "
                f"| - | - | - | - | - |")
    state, metrics = step(state, batch)
    jax.block_until_ready(metrics)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        state, metrics = step(state, batch)
        jax.block_until_ready(metrics)
        best = min(best, time.perf_counter() - start)
    rows.append(f"| {width} | sum of the rows above | | | | | {1e3 * total:.1f} | | | | | |")
    rows.append(f"| {width} | **whole M0 train step** (jit, donated) | batch {BATCH} | 1 | - | {1e3 * best:.1f} | "
                f"{1e3 * best:.1f} | {step_flops / 1e9:.2f} | 100 | {step_flops / best / 1e9:.0f} | "
                f"{100 * step_flops / best / 1e9 / peak:.0f} | - |")
    ops, _ = op_profile(step, state, batch, trace_steps)
    return rows, ops


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=float, nargs="+", default=[1.0, 0.25])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--trace-steps", type=int, default=5)
    parser.add_argument("--out", default="experiments/results/bench/layers.md")
    args = parser.parse_args()
    load_start = os.getloadavg()[0]
    peaks = matmul_peaks(args.repeats)
    rows, op_sections = [], []
    for width in args.widths:
        width_rows, ops = profile(width, args.repeats, peaks["float32"], args.trace_steps)
        rows += width_rows
        op_sections += ["", f"## The whole M0 step op by op, width {width} (jax.profiler, shortest of "
                        f"{args.trace_steps} steps)", "", *ops]
    lines = [f"# Per-layer profile of the M0 train step (`benchmarks/bench_layers.py {' '.join(sys.argv[1:])}`)", "",
             f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, load average "
             f"{load_start:.1f} at the start and {os.getloadavg()[0]:.1f} at the end (a shared machine: read "
             f"ratios, not absolute times); jax {jax.__version__} on {jax.devices()[0].platform}; batch {BATCH}, "
             f"input {SHAPE[0]}x{SHAPE[1]}x{SHAPE[2]}; best of {args.repeats} after a warm-up.", "",
             f"Matmul peak measured in this run (2048^3): float32 {peaks['float32']:.0f} GFLOP/s, bfloat16 "
             f"(float32 accumulation) {peaks['bfloat16']:.0f} GFLOP/s. `% peak` is against the float32 figure; "
             "`f32 / bf16` is the fwd+bwd time of the float32 convolution over the same convolution in bfloat16 "
             "(> 1: bfloat16 is faster). FLOPs are XLA's count for fwd+bwd; `% of step FLOPs` (count x FLOPs over "
             "the whole step's) does not depend on the load.", "",
             "| width | layer | shape | count | fwd ms | fwd+bwd ms | count x fwd+bwd ms | GFLOP (fwd+bwd) | "
             "% of step FLOPs | GFLOP/s | % peak | f32 / bf16 |", "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
             *rows, *op_sections]
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
