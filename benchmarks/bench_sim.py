"""Simulator speed: renderer frames per second and `rsmp simulate` episodes per second.

  .venv/bin/python benchmarks/bench_sim.py [--quick]

Measures, in one run on this machine: the jit-compiled renderer at 128 x 128 (depth + semantics
only, and with RGB), batches of 10 poses (one episode) and 40 poses, best of several repeats
after compilation, over a few generated scenes; the per-ray mode (every pixel its own plane,
the slow reference path) on the same poses for the ratio; and end-to-end `rsmp simulate`
(scene generation, motion, rendering, MCAP writing; compilation included) with 1 and 2 worker
processes. The target of the issue: 50,000 ten-step episodes in 30 minutes on 2 cores
(about 28 episodes/s, i.e. ~280 frames/s). Prints a markdown table and writes it to
experiments/results/bench/sim.md.
"""

import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _poses(scene, count, rng):
    from rsmp_jax.sim.agent import navigable

    cells = np.argwhere(navigable(scene, 0.18))
    pick = cells[rng.integers(len(cells), size=count)]
    return np.c_[(pick[:, 1] + 0.5) * scene.resolution, (pick[:, 0] + 0.5) * scene.resolution,
                 rng.uniform(-np.pi, np.pi, count)].astype(np.float32)


def _best_time(fn, repeats):
    """(best wall seconds, CPU seconds of that call summed over threads) of fn() after compiling."""
    import jax

    jax.block_until_ready(fn())  # compile
    best = (np.inf, np.inf)
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn())
        best = min(best, (time.perf_counter() - start, time.process_time() - cpu))
    return best


def bench_render(scenes, repeats):
    import jax.numpy as jnp

    from rsmp_jax.sim.materials import PALETTE
    from rsmp_jax.sim.render import Camera, render_arrays, render_fn

    rng = np.random.default_rng(0)
    palette = {k: jnp.asarray(v) for k, v in PALETTE.items()}
    camera = Camera()
    rows, overflow = [], []
    for with_rgb in (False, True):
        for batch in (10, 40):
            fn = render_fn(camera, scenes[0].resolution, 16, False, with_rgb)
            times = []
            for scene in scenes:
                arrays, poses = render_arrays(scene), jnp.asarray(_poses(scene, batch, rng))
                times.append(_best_time(lambda: fn(arrays, poses, 1.0, palette), repeats))
                overflow.append(bool(np.asarray(fn(arrays, poses, 1.0, palette)["overflow"]).any()))
            wall, cpu = np.mean(times, axis=0)
            rows.append(("column (fast)", "depth+semantic+rgb" if with_rgb else "depth+semantic", batch,
                         batch / wall, batch / cpu))
    slow = render_fn(camera, scenes[0].resolution, 16, True, False)
    arrays, poses = render_arrays(scenes[0]), jnp.asarray(_poses(scenes[0], 2, rng))
    wall, cpu = _best_time(lambda: slow(arrays, poses, 1.0, palette), 1)
    rows.append(("per-ray (reference)", "depth+semantic", 2, 2 / wall, 2 / cpu))
    return rows, any(overflow)


def _cpu_seconds():
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bench_simulate(episodes, workers):
    from rsmp_jax.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        start, cpu = time.perf_counter(), _cpu_seconds()
        code = main(["simulate", "--split", "train", "--episodes", str(episodes), "--episodes-per-scene", "10",
                     "--out", os.path.join(tmp, "eps"), "--workers", str(workers)])
        elapsed, cpu = time.perf_counter() - start, _cpu_seconds() - cpu
        size = sum(os.path.getsize(os.path.join(tmp, "eps", f)) for f in os.listdir(os.path.join(tmp, "eps")))
    assert code == 0
    return episodes / elapsed, episodes / cpu, size / episodes


def bench_steady(scene_count, per_scene):
    """In-process, after compilation: per scene, generate it and simulate + write `per_scene`
    episodes (what each worker does for a large dataset). -> (episodes / s, episodes / CPU-second)."""
    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.sim.simulate import simulate_episode
    from rsmp_jax.sim.generate import generate_scene
    from rsmp_jax.sim.scene import scene_seeds

    seeds = scene_seeds("test", scene_count + 1)
    simulate_episode(generate_scene(seeds[-1]), 0)  # compile
    with tempfile.TemporaryDirectory() as tmp:
        start, cpu = time.perf_counter(), time.process_time()
        for seed in seeds[:-1]:
            scene = generate_scene(seed)
            for k in range(per_scene):
                write_episode(os.path.join(tmp, f"{seed}_{k}.mcap"), simulate_episode(scene, seed * 1000 + k))
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    n = scene_count * per_scene
    return n / elapsed, n / cpu


def main():
    from rsmp_jax.sim.generate import generate_scene
    from rsmp_jax.sim.scene import scene_seeds

    quick = "--quick" in sys.argv
    scenes = [generate_scene(s) for s in scene_seeds("train", 2 if quick else 4)]
    start = time.perf_counter()
    for seed in scene_seeds("val", 10):
        generate_scene(seed)
    gen_s = (time.perf_counter() - start) / 10
    render_rows, overflow = bench_render(scenes, 2 if quick else 5)
    n = 20 if quick else 40
    steady = bench_steady(2 if quick else 4, 10)
    sim_rows = [(w,) + bench_simulate(n, w) for w in (1, 2)]
    load = os.getloadavg()
    lines = ["# Simulator benchmark", "",
             f"Machine: {os.cpu_count()} CPU cores, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
             "(1 / 5 / 15 min) while measuring; other jobs share these cores, so numbers are lower bounds.",
             f"Command: `.venv/bin/python benchmarks/bench_sim.py{' --quick' if quick else ''}`", "",
             "## Renderer, 128 x 128, HFOV 90 deg, max depth 10 m (jit, vmapped over poses; best of repeats)", "",
             "| mode | outputs | poses per call | frames / s (wall) | frames / CPU-second |", "|---|---|---|---|---|"]
    lines += [f"| {m} | {o} | {b} | {f:.1f} | {c:.1f} |" for m, o, b, f, c in render_rows]
    fast = max(c for m, o, b, f, c in render_rows if o == "depth+semantic" and m.startswith("column"))
    lines += ["", "Frames per CPU-second (all threads' CPU time of the call) is the figure that does not depend "
              "on how busy the machine is; two idle cores give at most twice it.", "",
              f"Column rendering is {fast / render_rows[-1][4]:.0f}x the per-ray reference (per CPU-second). "
              f"Segment overflow seen: {overflow}.", "",
              f"Scene generation: {gen_s * 1000:.0f} ms per checked house (mean of 10, retries included).", "",
              f"## `rsmp simulate`, {n} episodes of 10 steps at 128 x 128 with RGB, MCAP written", "",
              "Wall time of the whole command: scene generation, motion, rendering, writing. With 1 worker it runs "
              "in this process, whose renderer is already compiled; with 2, each spawned worker starts Python and "
              "JAX and compiles its own renderer, which a run this short does not amortise.", "",
              "| workers | episodes / s (wall) | episodes / CPU-second | MB per episode "
              "| 50,000 episodes, wall at this rate | on 2 idle cores (from CPU-seconds) |",
              "|---|---|---|---|---|---|"]
    lines += [f"| {w} | {e:.2f} | {c:.2f} | {b / 1e6:.2f} | {50_000 / e / 3600:.1f} h | {50_000 / (2 * c) / 60:.0f} min |"
              for w, e, c, b in sim_rows]
    lines += ["", "## Steady state (in one process, after compilation: scene generation, motion, rendering with "
              "RGB, MCAP writing)", "",
              "| episodes / s (wall) | episodes / CPU-second | 50,000 episodes on 2 idle cores (2 workers) |",
              "|---|---|---|",
              f"| {steady[0]:.2f} | {steady[1]:.2f} | {50_000 / (2 * steady[1]) / 60:.0f} min |"]
    text = "\n".join(lines) + "\n"
    print(text)
    out = os.path.join(ROOT, "experiments", "results", "bench", "sim.md")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=os.path.dirname(out), delete=False, suffix=".tmp") as f:
        f.write(text)
    os.replace(f.name, out)


if __name__ == "__main__":
    main()
