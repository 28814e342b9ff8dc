"""Tables and figures of an objectnav output folder (`rsmp objectnav report`).

`write_report(out, results, others=())`: reads OUT's records (rsmp_jax.objectnav.runner.read_records), with
the rows of the folders `others` beside them (`--with`: the same episodes, rules and mapping, another agent
setting), keeps the episodes every row finished (so rows compare on the same episodes), and writes into
`results`:
- results.json: per row the summary (rsmp_jax.objectnav.metrics: success, SPL, final distance, steps,
  mean and 95 % interval) overall and per target class, and the seconds per step of each phase; and
  every pair of rows compared episode by episode (metrics.paired: later row - earlier row, in the
  folder's row order);
- results.md: the same as Markdown tables;
- trajectories.png: one episode (the first common one, or `episode`) drawn top-down per row on the
  house's semantic map (start o, end x, target cells outlined);
- success_by_length.png: success rate per row against the episode's shortest path length (bins).
"""

from pathlib import Path

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.files import make_folder, save_figure, write_json, write_text
from rsmp_jax.objectnav.agent import PHASES
from rsmp_jax.objectnav.metrics import by_target, paired, summarise
from rsmp_jax.objectnav.runner import read_records

LENGTH_BINS = (0.0, 3.0, 5.0, 7.0, 9.0, np.inf)


def common_records(records: dict) -> dict:
    ids = set.intersection(*[{r["id"] for r in rs} for rs in records.values()]) if records else set()
    return {row: sorted((r for r in rs if r["id"] in ids), key=lambda r: r["id"]) for row, rs in records.items()}


def phase_seconds(records: list) -> dict:
    steps = max(sum(r["steps"] for r in records), 1)
    return {p: sum(r["seconds"][p] for r in records) / steps for p in PHASES}


def row_pairs(records: dict) -> dict:
    """{"second - first": metrics.paired(first, second)} for every pair of rows, first before second."""
    rows = list(records)
    return {f"{b} - {a}": paired(records[a], records[b]) for i, a in enumerate(rows) for b in rows[i + 1:]}


def decided(diff: dict, episodes: int) -> str:
    """'yes' when 0 lies outside the interval; one episode has no spread to build one from: never decided."""
    return "yes" if episodes > 1 and abs(diff["mean"]) > diff["ci95"] else "no"


def pair_table(pairs: dict) -> list:
    if not pairs:  # one row: nothing to pair
        return []
    lines = ["", "Paired by episode (later row - earlier row; mean +- 1.96 SE of the per-episode differences; "
             "decided = 0 lies outside the interval):", "",
             "| difference | success (points) | decided | SPL | decided | success only in the first / only in the second |",
             "|---|---|---|---|---|---|"]
    for name, d in pairs.items():
        lines.append(f"| {name} | {100 * d['success']['mean']:+.1f} +- {100 * d['success']['ci95']:.1f} | "
                     f"{decided(d['success'], d['episodes'])} | {d['spl']['mean']:+.3f} +- {d['spl']['ci95']:.3f} | "
                     f"{decided(d['spl'], d['episodes'])} | "
                     f"{d['only_first']} / {d['only_second']} |")
    return lines


def summary_tables(config: dict, results: dict, pairs: dict) -> str:
    lines = [f"# Object-goal navigation: `{config['name']}`, {config['split']} episodes\n",
             f"{next(iter(results.values()))['overall']['episodes'] if results else 0} episodes common to every row; "
             "mean +- 95 % interval (1.96 SE). Success: stop within "
             f"{config['rules']['success_m']} m of the target within {config['rules']['max_steps']} actions; "
             "SPL = success * shortest / max(shortest, path).\n",
             "| row | spec | success | SPL | distance at end (m) | steps |", "|---|---|---|---|---|---|"]
    for row, res in results.items():
        s = res["overall"]
        spec, _, note = config["rows"][row].partition(" (agent: ")
        lines.append(f"| {row} | `{spec}`{' (agent: ' + note if note else ''} | {100 * s['success']['mean']:.1f} +- {100 * s['success']['ci95']:.1f} % "
                     f"| {s['spl']['mean']:.3f} +- {s['spl']['ci95']:.3f} | {s['final_m']['mean']:.2f} +- "
                     f"{s['final_m']['ci95']:.2f} | {s['steps']['mean']:.0f} +- {s['steps']['ci95']:.0f} |")
    targets = sorted({t for res in results.values() for t in res["by_target"]})
    lines += pair_table(pairs)
    lines += ["", "Success (%) / SPL per target class (episodes):", "",
              "| row | " + " | ".join(targets) + " |", "|---" * (len(targets) + 1) + "|"]
    for row, res in results.items():
        cells = [f"{100 * res['by_target'][t]['success']['mean']:.0f} / {res['by_target'][t]['spl']['mean']:.2f} "
                 f"({res['by_target'][t]['episodes']})" for t in targets]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    lines += ["", "Seconds per step of the loop (this machine, under its load at the time):", "",
              "| row | " + " | ".join(PHASES) + " | total |", "|---" * (len(PHASES) + 2) + "|"]
    for row, res in results.items():
        sec = res["seconds_per_step"]
        lines.append(f"| {row} | " + " | ".join(f"{sec[p]:.4f}" for p in PHASES) + f" | {sum(sec.values()):.4f} |")
    return "\n".join(lines) + "\n"


def plot_trajectories(path, records: dict, episode: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rsmp_jax.classes import ID, colorize
    from rsmp_jax.sim.generate import generate_scene

    scene = generate_scene(episode["scene_seed"])
    image = colorize(scene.labels)
    target = scene.labels == ID[episode["target"]]
    fig, axes = plt.subplots(1, len(records), figsize=(4 * len(records), 4), squeeze=False)
    for ax, (row, rs) in zip(axes[0], records.items()):
        record = next(r for r in rs if r["id"] == episode["id"])
        poses = np.asarray(record["poses"]) / scene.resolution
        ax.imshow(image)
        ax.contour(target, levels=[0.5], colors="red", linewidths=1.0)
        ax.plot(poses[:, 0], poses[:, 1], "k-", lw=1.2)
        ax.plot(poses[0, 0], poses[0, 1], "go", ms=6)
        ax.plot(poses[-1, 0], poses[-1, 1], "rx", ms=8, mew=2)
        ax.set_title(f"{row}: {'success' if record['success'] else 'failure'}, SPL {record['spl']:.2f}, "
                     f"{record['steps']} steps", fontsize=8)
        ax.set_axis_off()
    fig.suptitle(f"{episode['id']}: find a {episode['target']} (shortest {episode['shortest_m']:.1f} m)", fontsize=9)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_success_by_length(path, records: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    labels = [f"{a:.0f}-{b:.0f}" if np.isfinite(b) else f">{a:.0f}" for a, b in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:])]
    for row, rs in records.items():
        rates = []
        for a, b in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:]):
            inside = [r["success"] for r in rs if a <= r["shortest_m"] < b]
            rates.append(100 * np.mean(inside) if inside else np.nan)
        ax.plot(labels, rates, "o-", label=row)
    ax.set_xlabel("shortest path to the target (m)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


# what rows of two folders must share to be compared episode by episode (the agent may differ: it is the point)
SHARED_KEYS = ("split", "rules", "mapping", "episode_lists")


def joined_records(out, others=()) -> tuple:
    """-> (config, {row: records}) of `out` with the rows of each folder in `others` beside its own (a
    folder holds one agent setting, so rows under other settings live in folders of their own). A joined
    row whose name is taken is named ROW@FOLDER; its spec says the agent settings it differs in."""
    config, records = read_records(out)
    specs, joined = dict(config["rows"]), []
    for other in others:
        theirs_config, theirs = read_records(other)
        for key in SHARED_KEYS:
            if theirs_config.get(key) != config.get(key):
                raise UserError(f"--with {other}: its {key} differs from {out}'s; rows compare only on the same "
                                "episodes under the same rules and mapping")
        differ = {k: v for k, v in theirs_config["agent"].items() if config["agent"].get(k) != v}
        note = f" (agent: {', '.join(f'{k} {v}' for k, v in differ.items())})" if differ else ""
        for row, rs in theirs.items():
            name = row if row not in records else f"{row}@{Path(other).name}"
            records[name], specs[name] = rs, theirs_config["rows"][row] + note
        joined.append(str(other))
    return {**config, "rows": specs, "joined": joined}, records


def write_report(out, results_dir=None, episode_id=None, others=()) -> Path:
    from rsmp_jax.objectnav.episodes import read_episodes
    from rsmp_jax.objectnav.runner import episode_list_path

    config, records = joined_records(out, others)
    records = common_records(records)
    if not records or not next(iter(records.values())):
        raise UserError(f"{out}: no episode finished by every row yet; run or resume it first")
    results_dir = Path(results_dir or Path(out) / "report")
    make_folder(results_dir, "--results")
    results = {row: {"overall": summarise(rs), "by_target": by_target(rs), "seconds_per_step": phase_seconds(rs)}
               for row, rs in records.items()}
    pairs = row_pairs(records)
    write_json(results_dir / "results.json", {"config": config, "rows": results, "paired": pairs})
    write_text(results_dir / "results.md", summary_tables(config, results, pairs))
    episodes = {e["id"]: e for e in read_episodes(episode_list_path(config, config["split"]))[0]}
    first = episode_id or next(iter(records.values()))[0]["id"]
    if first not in episodes or first not in {r["id"] for r in next(iter(records.values()))}:
        raise UserError(f"--episode {first}: not an episode every row finished in {out}")
    plot_trajectories(results_dir / "trajectories.png", records, episodes[first])
    plot_success_by_length(results_dir / "success_by_length.png", records)
    return results_dir
