"""Navigation speed: frozen-feature extraction, head training, closed-loop control steps.

    .venv/bin/python benchmarks/bench_nav.py          # prints a table, writes experiments/results/bench/nav.md

Rows, measured side by side in one run on this machine (timings exclude compilation):
- EfficientNet-Lite0 features, jit, batches of 1 / 8 / 32 at 128 x 128 and 224 x 224: images/s;
  and at 128 x 128 with XLA's grouped convolution for the depthwise layers (the slow reference).
- One FC+softmax head (Eqs. 3-5): 300 Adam epochs on 1600 cached features of the `small`
  config's pooling (5632-d for "layout"), 9 classes.
- Closed loop on the navigation building: steps/s of render -> features -> heads -> controller
  -> noisy robot, for 1 and 10 episodes in lock step, against the 5 Hz real-time target; and the
  same loop with oracle perception (controller + robot only).
"""

import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "experiments"))

import nav as nav_config  # noqa: E402

from rsmp_jax.nav import closed_loop, efficientnet, experiment, heads  # noqa: E402
from rsmp_jax.nav.collect import _features  # noqa: E402
from rsmp_jax.nav.regions import SRM_NAMES, prm_names, rrm_names  # noqa: E402


def timed(fn, repeats):
    fn()  # compile / warm up
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def main():
    rows = []
    ncfg = nav_config.get_config("small")
    pooling, relu = ncfg["features"], ncfg["heads"]["relu_logits"]
    params = efficientnet.load_params()
    rng = np.random.default_rng(0)
    for size in (128, 224):
        for batch in (1, 8, 32):
            x = rng.integers(0, 256, (batch, size, size, 3), dtype=np.uint8)
            sec = timed(lambda: _features(params, x, pooling).block_until_ready(), 3)
            rows.append((f"features {size}x{size}, batch {batch}", f"{batch / sec:.1f} images/s", f"{1000 * sec / batch:.0f} ms/image"))

    # the same network with XLA's grouped convolution for the depthwise layers (the first round's code)
    def grouped(x, conv, stride=1):
        return jax.lax.conv_general_dilated(x, conv["w"], (stride, stride), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"),
                                            feature_group_count=x.shape[-1]) + conv["b"]
    fast, efficientnet.depthwise = efficientnet.depthwise, grouped
    slow = jax.jit(lambda p, im: efficientnet.features(p, im, pooling))  # a new function: no reuse of _features' trace
    x = rng.integers(0, 256, (8, 128, 128, 3), dtype=np.uint8)
    sec = timed(lambda: slow(params, x).block_until_ready(), 2)
    efficientnet.depthwise = fast
    rows.append(("features 128x128, batch 8, grouped-conv depthwise (before)", f"{8 / sec:.1f} images/s", f"{1000 * sec / 8:.0f} ms/image"))

    dim = int(_features(params, x[:1], pooling).shape[-1])
    feats = np.abs(rng.normal(size=(2000, dim))).astype(np.float32)
    labels = rng.integers(0, 9, 2000)
    cfg = dict(ncfg["heads"], epochs=300)
    p0 = heads.init(jax.random.PRNGKey(0), feats, 9)
    sec = timed(lambda: heads.fit(p0, jax.random.PRNGKey(1), (feats[:1600], labels[:1600]), (feats[1600:], labels[1600:]), cfg), 1)
    rows.append((f"head training, 300 epochs, 1600 x {dim} -> 9", f"{sec:.2f} s", f"{1000 * sec / 300:.1f} ms/epoch"))

    env = experiment.environment(ncfg["building"], ncfg)
    b = env["building"]
    names = {"prm": list(prm_names(b)), "rrm": list(rrm_names(b)), "srm": list(SRM_NAMES)}
    head_params = {k: heads.init(jax.random.PRNGKey(i), feats, len(names[k])) for i, k in enumerate(names)}
    dt = ncfg["robot"]["dt"]
    for episodes in (1, 10):
        loop_cfg = dict(control=ncfg["control"], robot=ncfg["robot"], relu_logits=relu, max_steps=30,
                        batch=episodes, pooling=pooling)
        tasks = experiment.table4_tasks(b, ncfg, 2)[:episodes]
        perceptions = {"images": closed_loop.image_perception(env["render"], {"features": params, "heads": head_params}, loop_cfg),
                       "oracle": closed_loop.oracle_perception(b)}
        for kind, perceive in perceptions.items():
            sec = timed(lambda: closed_loop.run(tasks, env, perceive, names, loop_cfg), 1)
            steps = episodes * loop_cfg["max_steps"]
            rate = steps / sec
            rows.append((f"closed loop, {kind} perception, {episodes} episode(s)", f"{rate:.1f} steps/s",
                         f"{rate * dt:.1f}x real time at {1 / dt:.0f} Hz"))

    width = max(len(r[0]) for r in rows)
    lines = [f"# Navigation benchmark ({jax.devices()[0].platform}, {os.cpu_count()} cores, shared)", "",
             "| measurement | rate | per item |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    for a, b_, c in rows:
        print(f"{a:<{width}}  {b_:>16}  {c}")
    out = os.path.join(os.path.dirname(__file__), "..", "experiments", "results", "bench", "nav.md")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n\nMade by `.venv/bin/python benchmarks/bench_nav.py`.\n")
    os.replace(out + ".tmp", out)


if __name__ == "__main__":
    main()
