"""Object-goal navigation loop cost: episodes/s of the whole loop and where the time goes.

    .venv/bin/python benchmarks/bench_objectnav.py [EPISODES] [MAX_STEPS]
        # prints a table, writes experiments/results/bench/objectnav.md

The first EPISODES (default 2) val episodes of the committed list, each row of experiments/objectnav.py's
`small` config (no prediction, the shipped model every k steps, the oracle) with at most MAX_STEPS
(default 80) actions, after a warm-up episode that compiles everything (not timed). Per row:
episodes/s and steps/s of the whole loop (scene generation excluded), and milliseconds per step of
each phase: render (the RGB-D-semantic camera, depth + semantics), accumulate (the accumulator step and
reading the canvas), predict (the map predictor, amortised over k steps, and pasting into the canvas),
plan (belief, obstacles, Dijkstra from the agent, goal choice, steering). Single-threaded XLA on one
core (XLA_FLAGS as the project's helpers run); the load of the machine is printed with the table.
"""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "experiments"))

import objectnav as objectnav_config  # noqa: E402

from rsmp_jax.files import write_text  # noqa: E402
from rsmp_jax.mapping.config import MapConfig  # noqa: E402
from rsmp_jax.objectnav.agent import PHASES, run_episode  # noqa: E402
from rsmp_jax.objectnav.episodes import read_episodes  # noqa: E402
from rsmp_jax.objectnav.runner import episode_list_path, parse_row  # noqa: E402
from rsmp_jax.sim.generate import generate_scene  # noqa: E402
from rsmp_jax.sim.render import Camera  # noqa: E402


def main(count: int = 2, max_steps: int = 80) -> str:
    config = objectnav_config.get_config("small")
    rules = {**config["rules"], "max_steps": max_steps}
    episodes = read_episodes(episode_list_path(config, "val"))[0][:count]
    scenes = {e["scene_seed"]: generate_scene(e["scene_seed"]) for e in episodes}
    map_config = MapConfig(**config["mapping"])
    lines = [f"# Object-goal navigation loop cost ({count} val episodes, at most {max_steps} actions each)\n",
             f"Load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; single-threaded XLA.\n",
             "| row | episodes/s | steps/s | " + " | ".join(f"{p} ms/step" for p in PHASES) + " |",
             "|---" * (3 + len(PHASES)) + "|"]
    for name, spec in config["rows"].items():
        row = parse_row(name, spec, config["agent"])
        run_episode(scenes[episodes[0]["scene_seed"]], episodes[0], row, config["agent"],
                    {**rules, "max_steps": 12}, map_config, Camera())  # warm-up: compile
        tic, steps, seconds = time.perf_counter(), 0, dict.fromkeys(PHASES, 0.0)
        for episode in episodes:
            record = run_episode(scenes[episode["scene_seed"]], episode, row, config["agent"], rules, map_config,
                                 Camera())
            steps += record["steps"]
            for p in PHASES:
                seconds[p] += record["seconds"][p]
        wall = time.perf_counter() - tic
        lines.append(f"| {name} | {count / wall:.3f} | {steps / wall:.1f} | "
                     + " | ".join(f"{1000 * seconds[p] / max(steps, 1):.1f}" for p in PHASES) + " |")
        print(lines[-1], flush=True)
    table = "\n".join(lines) + "\n\nCommand: `.venv/bin/python benchmarks/bench_objectnav.py " + f"{count} {max_steps}`\n"
    write_text(os.path.join(os.path.dirname(__file__), "..", "experiments", "results", "bench", "objectnav.md"), table)
    return table


if __name__ == "__main__":
    print(main(*[int(a) for a in sys.argv[1:3]]))
