"""Rewrites of the width-0.25 step's costliest ops, each side by side with what the layers do now.

    .venv/bin/python benchmarks/bench_alternatives.py [--repeats 5] [--parts ops flat step] [--models m0 m5 sscnav]
        [--out experiments/results/bench/alternatives.md]

Meant for the cpu campaign's setting: one thread per process, as its lanes run
(`XLA_FLAGS="--xla_cpu_multi_thread_eigen=false" taskset -c 0 ...`, docs/training.md), and timed in
CPU seconds of this process (`time.process_time`), which a loaded machine inflates far less than
wall time (on the shared 2-core machine a niced process gets 5-10 % of a core; wall times are then
10-20x the CPU times and jump from run to run). Median of `--repeats` interleaved calls after a
warm-up; every variant's result is compared with the reference's (max |difference|, relative to
the reference's largest value).

- stem: L2M's 7x7 / 2 stem (8 x 64 x 64 x 27 -> 16), forward, and forward + kernel gradient (its
  input is the network's: no input gradient): XLA's convolution; a 4 x 4 convolution on the 2 x 2
  space-to-depth input (35 x 35 x 108); one im2col matrix product over the 49 taps; the sum of four
  stride-1 convolutions over the even / odd rows and columns (polyphase).
- kernel gradient of the 64 x 64 decoder convolution "full" (8 x 64 x 64 x 48 -> 16, 3 x 3):
  XLA's; 9 matrix products of contiguous row-shifted slices of the flattened padded input; one
  matrix product against the 9 shifted copies of the cotangent.
- conv of a concatenation ("full": 32 upsampled + 16 full-resolution channels; "up0": 64 + 16 at
  32 x 32) against the sum of two convolutions with the kernel's two slices (no concatenation),
  forward + backward.
- the pixel cross-entropy (8 x 64 x 64 x 27 logits), value and gradient: today's logsumexp minus
  the label's logit, against log_softmax then take_along_axis (what it was).
- flat (slow: six compilations of whole steps): 1x1 convolutions and the other channel products as the
  N-D contraction `x (..., K) @ w` (what they were) against one 2-D product over the flattened
  leading axes (`layers.matmul_last`, today), fwd + bwd at the shapes of the UNet's laterals and
  SSCNav's 1x1 blocks; SSCNav's stride-2 transposed convolutions as XLA's convolution of the dilated
  input (what they were) against the polyphase form (today), fwd + bwd at its three up-sampling
  shapes; then whole train steps of M0, M5 and SSCNav at width 0.5 (the cpu_wide protocol's), each
  compiled with both changes and without.
- step (slow: six compilations of the whole step; not run unless asked): the M0 train step at width 0.25 compiled with
  XLA:CPU's library fusion types as today (the default); YNNPACK with only dots and convolutions,
  those plus element-wise, and none; XNNPACK convolutions, and XNNPACK dots + convolutions.
"""

import argparse
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.files import write_text
from rsmp_jax.graph import reasoning
from rsmp_jax.models import build_model, sscnav
from rsmp_jax.models.losses import pixel_cross_entropy
from rsmp_jax.nn import layers
from rsmp_jax.train.optim import adam
from rsmp_jax.train.step import init_train_state, make_train_step

sys.path.insert(0, os.path.dirname(__file__))
from bench_train import SHAPE, random_batch  # noqa: E402

BATCH = 8
FUSION = "LIBRARY_FUSION_TYPE_"
YNN_OPTION, XNN_OPTION = "xla_cpu_experimental_ynn_fusion_type", "xla_cpu_experimental_xnn_fusion_type"
STEP_OPTIONS = {"default (today)": {},
                "YNNPACK: dots + convolutions": {YNN_OPTION: f"{FUSION}INDIVIDUAL_DOT,{FUSION}INDIVIDUAL_CONVOLUTION"},
                "YNNPACK: dots + convolutions + element-wise":
                    {YNN_OPTION: f"{FUSION}INDIVIDUAL_DOT,{FUSION}INDIVIDUAL_CONVOLUTION,{FUSION}ELTWISE"},
                "YNNPACK: none": {YNN_OPTION: ""},
                "XNNPACK: convolutions": {XNN_OPTION: f"{FUSION}INDIVIDUAL_CONVOLUTION"},
                "XNNPACK: dots + convolutions": {XNN_OPTION: f"{FUSION}INDIVIDUAL_DOT,{FUSION}INDIVIDUAL_CONVOLUTION"}}


def conv(x, w, stride=1, pad=1):
    return jax.lax.conv_general_dilated(x, w, (stride, stride), ((pad, pad), (pad, pad)),
                                        dimension_numbers=("NHWC", "HWIO", "NHWC"))


def space_to_depth(x):
    b, h, w, c = x.shape
    return x.reshape(b, h // 2, 2, w // 2, 2, c).transpose(0, 1, 3, 2, 4, 5).reshape(b, h // 2, w // 2, 4 * c)


def stem_space_to_depth(x, w):
    """7x7/2 = 4x4/1 on the 2x2 space-to-depth input: tap (2e + a, 2f + d) sits at (e, f), channel (a, d, c)."""
    kh, kw, c, f = w.shape
    w8 = jnp.pad(w, ((0, 8 - kh), (0, 8 - kw), (0, 0), (0, 0)))
    w4 = w8.reshape(4, 2, 4, 2, c, f).transpose(0, 2, 1, 3, 4, 5).reshape(4, 4, 4 * c, f)
    return conv(space_to_depth(jnp.pad(x, ((0, 0), (3, 3), (3, 3), (0, 0)))), w4, 1, 0)


def stem_im2col(x, w):
    xp = jnp.pad(x, ((0, 0), (3, 3), (3, 3), (0, 0)))
    oh, ow = x.shape[1] // 2, x.shape[2] // 2
    taps = [xp[:, i:i + 2 * oh - 1:2, j:j + 2 * ow - 1:2] for i in range(7) for j in range(7)]
    return jnp.concatenate(taps, -1) @ w.reshape(-1, w.shape[-1])


def stem_polyphase(x, w):
    xp = jnp.pad(x, ((0, 0), (3, 3), (3, 3), (0, 0)))
    oh, ow = x.shape[1] // 2, x.shape[2] // 2
    out = 0.0
    for a in (0, 1):
        for b in (0, 1):
            wa = w[a::2, b::2]
            out = out + conv(xp[:, a::2, b::2][:, :oh + wa.shape[0] - 1, :ow + wa.shape[1] - 1], wa, 1, 0)
    return out


def _flat(x, g):
    """Padded input and zero-padded cotangent as rows of pixels: tap (i, j) is a shift by i Wp + j rows."""
    xp = jnp.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    b, hp, wp, c = xp.shape
    gp = jnp.pad(g, ((0, 0), (0, 2), (0, 2), (0, 0)))
    return xp.reshape(-1, c), gp.reshape(-1, g.shape[-1]), wp


def kernel_grad_shifted_inputs(x, g):
    rows, cot, wp = _flat(x, g)
    m = rows.shape[0] - (2 * wp + 2)
    taps = [rows[i * wp + j:i * wp + j + m].T @ cot[:m] for i in range(3) for j in range(3)]
    return jnp.stack(taps).reshape(3, 3, x.shape[-1], g.shape[-1])


def kernel_grad_shifted_cotangent(x, g):
    rows, cot, wp = _flat(x, g)
    n = rows.shape[0]
    shifted = jnp.concatenate([jnp.pad(cot, ((i * wp + j, 0), (0, 0)))[:n] for i in range(3) for j in range(3)], -1)
    return (rows.T @ shifted).reshape(x.shape[-1], 3, 3, g.shape[-1]).transpose(1, 2, 0, 3)


def conv_of_concat(a, b, w):
    return conv(jnp.concatenate([jax.nn.relu(a), jax.nn.relu(b)], -1), w)


def sum_of_convs(a, b, w):
    return conv(jax.nn.relu(a), w[:, :, :a.shape[-1]]) + conv(jax.nn.relu(b), w[:, :, a.shape[-1]:])


def cross_entropy_log_softmax(logits, labels):
    """pixel_cross_entropy as it was: the log-probabilities formed, then the label's taken."""
    return -jnp.mean(jnp.take_along_axis(jax.nn.log_softmax(logits, -1), labels[..., None], -1))


def cpu_times(fns: dict, args, repeats: int) -> dict:
    """name -> (median CPU s, median wall s), calls interleaved."""
    for fn in fns.values():
        jax.block_until_ready(fn(*args))
    cpu, wall = {n: [] for n in fns}, {n: [] for n in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start, start_wall = time.process_time(), time.perf_counter()
            jax.block_until_ready(fn(*args))
            cpu[name].append(time.process_time() - start)
            wall[name].append(time.perf_counter() - start_wall)
    return {n: (float(np.median(cpu[n])), float(np.median(wall[n]))) for n in fns}


def rel_error(got, want) -> float:
    got, want = jax.tree.leaves(got), jax.tree.leaves(want)
    return max(float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))) for a, b in zip(got, want))


def table(title, fns: dict, args, repeats) -> list[str]:
    """Rows of one comparison: the first of `fns` is the reference."""
    outputs = {name: fn(*args) for name, fn in fns.items()}
    ref_name = next(iter(fns))
    times = cpu_times(fns, args, repeats)
    base = times[ref_name][0]
    return [f"| {title} | {name} | {1e3 * cpu:.1f} | {base / cpu:.2f}x | {1e3 * wall:.0f} | "
            f"{rel_error(outputs[name], outputs[ref_name]):.1e} |" for name, (cpu, wall) in times.items()]


def forward_backward(fn, fixed: int = 0):
    """-> jitted (*args, g) -> (fn(*args), the vjp of cotangent g with respect to the args after the first `fixed`)."""

    def both(*args):
        *args, g = args
        y, vjp = jax.vjp(lambda *free: fn(*args[:fixed], *free), *args[fixed:])
        return y, vjp(g)

    return jax.jit(both)


def op_rows(repeats: int) -> list[str]:
    keys = iter(jax.random.split(jax.random.key(0), 16))
    normal = lambda shape, scale=1.0: scale * jax.random.normal(next(keys), shape)
    rows = []
    x, w = jax.random.uniform(next(keys), (BATCH, 64, 64, 27)), normal((7, 7, 27, 16), 0.05)
    g = normal((BATCH, 32, 32, 16))
    stems = {"XLA conv 7x7/2 (today)": lambda x, w: conv(x, w, 2, 3), "space-to-depth + 4x4 conv": stem_space_to_depth,
             "im2col, one matmul": stem_im2col, "polyphase, 4 convs": stem_polyphase}
    rows += table("stem fwd", {n: jax.jit(f) for n, f in stems.items()}, (x, w), repeats)
    rows += table("stem fwd + kernel grad", {n: forward_backward(f, fixed=1) for n, f in stems.items()},
                  (x, w, g), repeats)
    x, g = normal((BATCH, 64, 64, 48)), normal((BATCH, 64, 64, 16))
    grads = {"XLA (today)": jax.jit(lambda x, g: jax.vjp(lambda w: conv(x, w), jnp.zeros((3, 3, 48, 16)))[1](g)[0]),
             "9 matmuls, shifted inputs": jax.jit(kernel_grad_shifted_inputs),
             "1 matmul, shifted cotangents": jax.jit(kernel_grad_shifted_cotangent)}
    rows += table("full kernel grad", grads, (x, g), repeats)
    for name, hw, ca, cb, f in (("full", 64, 32, 16, 16), ("up0", 32, 64, 16, 32)):
        a, b, g = normal((BATCH, hw, hw, ca)), normal((BATCH, hw, hw, cb)), normal((BATCH, hw, hw, f))
        w = normal((3, 3, ca + cb, f), 0.1)
        rows += table(f"{name} conv of concat, fwd + bwd", {"concatenate, one conv (today)": forward_backward(conv_of_concat),
                                                             "sum of two convs": forward_backward(sum_of_convs)},
                      (a, b, w, g), repeats)
    logits, labels = normal((BATCH, 64, 64, 27), 3.0), jax.random.randint(next(keys), (BATCH, 64, 64), 0, 27)
    rows += table("cross-entropy, value and gradient", {
        "logsumexp - logits[label] (today)": jax.jit(jax.value_and_grad(pixel_cross_entropy)),
        "log_softmax, then take_along_axis (before)": jax.jit(jax.value_and_grad(cross_entropy_log_softmax))},
        (logits, labels), repeats)
    return rows


def nd_matmul(x, w):
    """x (..., K) @ w (K, N) as one N-D contraction (the layers' form before `layers.matmul_last`)."""
    return x @ w


def flat_op_rows(repeats: int) -> list[str]:
    keys = iter(jax.random.split(jax.random.key(1), 32))
    rows = []
    for hw, k, n in ((64, 16, 27), (32, 64, 16), (8, 128, 128), (8, 256, 256)):
        x, w = jax.random.normal(next(keys), (BATCH, hw, hw, k)), jax.random.normal(next(keys), (k, n)) / k ** 0.5
        g = jax.random.normal(next(keys), (BATCH, hw, hw, n))
        rows += table(f"{BATCH}x{hw}x{hw}x{k} @ {k}x{n}, fwd + bwd",
                      {"N-D contraction (before)": forward_backward(nd_matmul),
                       "flattened 2-D product (today)": forward_backward(layers.matmul_last)}, (x, w, g), repeats)
    for hw, c in ((8, 32), (16, 32), (32, 32)):  # SSCNav's up4, up5, top at width 0.5: (hw -> 2 hw), 3x3, padding 1
        x, w = jax.random.normal(next(keys), (BATCH, hw, hw, c)), jax.random.normal(next(keys), (3, 3, c, c)) / c
        g = jax.random.normal(next(keys), (BATCH, 2 * hw, 2 * hw, c))
        forms = {"dilated-input convolution (before)": sscnav.dilated_conv_transpose,
                 "polyphase, 4 convolutions (today)": sscnav.polyphase_conv_transpose}
        rows += table(f"transposed conv {BATCH}x{hw}x{hw}x{c} -> {2 * hw}x{2 * hw}, fwd + bwd",
                      {name: forward_backward(lambda x, w, f=f: f(x, w, 2, 1, 1)) for name, f in forms.items()},
                      (x, w, g), repeats)
    return rows


def step_cpu_times(steps: dict, states: dict, batch, repeats: int) -> dict:
    """key -> [CPU s of each call]: the compiled steps called in turn `repeats` times, each on its own state."""
    cpu = {key: [] for key in steps}
    for _ in range(repeats):
        for key, step in steps.items():
            start = time.process_time()
            states[key], m = step(states[key], batch)
            jax.block_until_ready(m)
            cpu[key].append(time.process_time() - start)
    return cpu


def flat_step_rows(repeats: int, models) -> list[str]:
    """Whole train steps at width 0.5: N-D channel products and dilated transposed convolutions
    (before) against today's flattened products and polyphase transposed convolutions."""
    batch = jax.device_put(random_batch(0))
    steps, states, metrics = {}, {}, {}
    today = layers.matmul_last, sscnav.polyphase_conv_transpose
    for model_name in models:
        for form, (matmul, transpose) in (("before", (nd_matmul, sscnav.dilated_conv_transpose)), ("today", today)):
            # module attributes the layers read when the step is traced
            layers.matmul_last = reasoning.matmul_last = matmul
            sscnav.polyphase_conv_transpose = transpose
            model, opt = build_model({"name": model_name, "width": 0.5}), adam(2e-3)
            state = init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE)
            steps[model_name, form] = make_train_step(model, opt).lower(state, batch).compile()
            states[model_name, form], metrics[model_name, form] = steps[model_name, form](state, batch)
    layers.matmul_last = reasoning.matmul_last = today[0]
    sscnav.polyphase_conv_transpose = today[1]
    cpu = step_cpu_times(steps, states, batch, repeats)
    rows = []
    for (model_name, form), times in cpu.items():
        ref = (model_name, "before")
        base, norm = float(np.median(cpu[ref])), float(metrics[ref]["grad_norm"])
        rows.append(f"| {model_name} | {form} | {1e3 * np.median(times):.1f} | {base / np.median(times):.2f}x | "
                    f"{abs(float(metrics[model_name, form]['grad_norm']) - norm) / norm:.1e} |")
    return rows


def step_rows(repeats: int) -> list[str]:
    model, opt = build_model({"name": "m0", "width": 0.25}), adam(2e-4)
    batch = jax.device_put(random_batch(0))
    steps, states, metrics = {}, {}, {}
    for name, options in STEP_OPTIONS.items():
        state = init_train_state(model, opt, jax.random.PRNGKey(0), SHAPE)
        steps[name] = make_train_step(model, opt).lower(state, batch).compile(options or None)
        states[name], metrics[name] = steps[name](state, batch)
    cpu = step_cpu_times(steps, states, batch, repeats)
    ref = next(iter(steps))
    base = float(np.median(cpu[ref]))
    return [f"| {name} | {1e3 * np.median(cpu[name]):.1f} | {base / np.median(cpu[name]):.2f}x | "
            f"{abs(float(metrics[name]['grad_norm']) - float(metrics[ref]['grad_norm'])) / float(metrics[ref]['grad_norm']):.1e} |"
            for name in steps]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--parts", nargs="+", choices=("ops", "flat", "step"), default=["ops"],
                        help="ops: the single-op rewrites; flat: N-D against flattened channel products, ops and "
                             "whole steps at width 0.5; step: the whole step under XLA's YNNPACK / XNNPACK fusion options")
    parser.add_argument("--models", nargs="+", choices=("m0", "m5", "sscnav"), default=["m0", "m5", "sscnav"],
                        help="the whole steps of the flat part")
    parser.add_argument("--out", default="experiments/results/bench/alternatives.md")
    args = parser.parse_args()
    load_start = os.getloadavg()[0]
    rows = (op_rows(args.repeats) if "ops" in args.parts else []) + (flat_op_rows(args.repeats) if "flat" in args.parts else [])
    flat_steps = flat_step_rows(args.repeats, args.models) if "flat" in args.parts else []
    step = step_rows(args.repeats) if "step" in args.parts else []
    lines = [f"# Rewrites of the costliest ops, side by side (`benchmarks/bench_alternatives.py {' '.join(sys.argv[1:])}`)", "",
             f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, XLA_FLAGS="
             f"`{os.environ.get('XLA_FLAGS', '')}`, load average {load_start:.1f} at the start and "
             f"{os.getloadavg()[0]:.1f} at the end; jax {jax.__version__}; batch {BATCH}. CPU ms: this process's "
             f"CPU time per call (median of {args.repeats} interleaved calls); `gain` is the first row's CPU time "
             "over this row's (> 1: faster than the first row); wall ms for reference only (inflated by the load).", "",
             *(["| op | variant | CPU ms | gain | wall ms | max rel. difference |", "|---|---|---:|---:|---:|---:|", *rows]
               if rows else [])]
    if flat_steps:
        lines += ["", "Whole train steps at width 0.5 (cpu_wide), batch 8, Adam: before = every channel product "
                  "(1x1 convolutions, im2col, dense, the GCN's Theta) an N-D contraction and SSCNav's transposed "
                  "convolutions on the dilated input; today = flattened products and polyphase transposed "
                  "convolutions (relative difference of the first step's gradient norm).", "",
                  "| model | layers | CPU ms per step | gain | grad-norm difference |",
                  "|---|---|---:|---:|---:|", *flat_steps]
    if step:
        lines += ["", "Whole M0 train step, width 0.25, by XLA:CPU's library fusion types "
                  f"(`{YNN_OPTION}`, `{XNN_OPTION}`; relative difference of the first step's gradient norm).", "",
                  "| library fusions | CPU ms per step | gain | grad-norm difference |", "|---|---:|---:|---:|", *step]
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
