"""Reports of the navigation experiments: summaries, Markdown tables and trajectory figures.

    summary(results)                        success, path ratio, collisions, steps of closed-loop runs
    plot_trajectories(results, env, path, title, zoom=None)   runs drawn on the building map (PNG)
    start_views(env, tasks, path)           the camera's first image of each start (PNG)
    plot_confusion(confusion, names, path, title)   a head's confusion matrix (PNG)
    write_reports(cfg, out, summary, r4, r10, variant_rows)   out/table3.md and out/navigation.md
    write_table3(cfg, out, summary)         out/table3.md only
    validation_markdown(cfg, tasks, rows)   out/validation.md's text

`results` are the dicts of `closed_loop.run`; `env` is `experiment.environment(...)`. Every file is
written atomically (rsmp_jax.files).
"""

import os

import numpy as np

from rsmp_jax.files import save_figure, write_image, write_text
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import efficientnet, regions

HEADS = ("prm", "rrm", "srm")
TITLES = {"prm": "PRM", "rrm": "3RM", "srm": "SRM"}
PAPER_TABLE3 = {"prm": (9, 74600, 7460, 96.8), "rrm": (21, 83750, 8375, 94.2), "srm": (9, 136580, 13658, 96.5)}


def summary(results):
    ok = [r for r in results if r["success"]]
    ratio = [r["path_length"] / r["shortest"] for r in ok if r["shortest"] > 0]
    return {"episodes": len(results), "success": len(ok), "success_rate": len(ok) / max(1, len(results)),
            "path_ratio": float(np.mean(ratio)) if ratio else float("nan"),
            "collisions": float(np.mean([r["collisions"] for r in results])) if results else float("nan"),
            "steps": float(np.mean([r["steps"] for r in results])) if results else float("nan")}


def plot_trajectories(results, env, path, title, zoom=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rsmp_jax import classes

    grid, b = env["grid"], env["building"]
    res = grid["resolution"]
    h, w = grid["labels"].shape
    fig, ax = plt.subplots(figsize=(10, 7.5))
    ax.imshow(classes.colorize(grid["labels"]), origin="lower", extent=(0, w * res, 0, h * res))
    for lane in bld.lanes(b):
        ax.plot([lane.start[0], lane.end[0]], [lane.start[1], lane.end[1]], ":", color="grey", lw=0.8)
    for reg in regions.rotation_regions(b):
        ax.plot(*reg.centre, "+", color="royalblue", ms=6)
    cmap = plt.get_cmap("tab10")
    for k, r in enumerate(results):
        t = r["trajectory"]
        ax.plot(t[:, 0], t[:, 1], "-", color=cmap(k % 10), lw=1.2, alpha=0.85,
                label=f"{r['task']} s{r['seed']}: {'ok' if r['success'] else 'FAIL'}")
        ax.plot(t[0, 0], t[0, 1], "o", color=cmap(k % 10), ms=4)
        ax.plot(t[-1, 0], t[-1, 1], "x" if not r["success"] else "s", color=cmap(k % 10), ms=6)
    if zoom:
        ax.set_xlim(zoom[0], zoom[2])
        ax.set_ylim(zoom[1], zoom[3])
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for room in b.rooms:
        x0, y0, x1, y1 = room.interior
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, f"Room {room.index}\n{room.style}", ha="center", fontsize=8, alpha=0.7)
    if 0 < len(results) <= 20:
        ax.legend(fontsize=6, loc="upper right", ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_confusion(confusion, names, path, title):
    """A (C, C) confusion matrix (rows: true class) as a row-normalised heat map with counts (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conf = np.asarray(confusion, np.float64)
    norm = conf / np.maximum(conf.sum(1, keepdims=True), 1)
    n = len(names)
    fig, ax = plt.subplots(figsize=(2.5 + 0.42 * n, 2 + 0.38 * n))
    im = ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(n):
        for j in range(n):
            if conf[i, j]:
                ax.text(j, i, int(conf[i, j]), ha="center", va="center", fontsize=6, color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(n), names, rotation=90, fontsize=7)
    ax.set_yticks(range(n), names, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=8)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def start_views(env, tasks, path):
    """Table 4's "images observed by the robot's camera": the first frame of each start state."""
    import cv2

    first = {}
    for t in tasks:
        first.setdefault(t.name, t.start)
    rgb = np.asarray(env["render"](np.array(list(first.values()))))
    tiles = [cv2.putText(np.array(img), name, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1)
             for name, img in zip(first, rgb)]
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    write_image(path, np.concatenate(rows, axis=0))


def results_table(results):
    lines = ["| task | seed | success | goals reached | path (m) | shortest (m) | ratio | collisions | steps |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        got = sum(l["reached"] for l in r["legs"])
        ratio = r["path_length"] / r["shortest"] if r["success"] and r["shortest"] > 0 else float("nan")
        lines.append(f"| {r['task']} | {r['seed']} | {'yes' if r['success'] else 'no'} | {got}/{len(r['goals'])} | "
                     f"{r['path_length']:.2f} | {r['shortest']:.2f} | {ratio:.2f} | {r['collisions']} | {r['steps']} |")
    return "\n".join(lines)


def failures(results):
    out = []
    for r in results:
        if r["success"]:
            continue
        last = r["legs"][-1] if r["legs"] else {}
        events = "; ".join(f"t{t}: {e}" for t, e in last.get("events", [])[-4:])
        out.append(f"- {r['task']} seed {r['seed']}: goal {last.get('goal')} not reached, stopped in "
                   f"{last.get('stopped_in')} after {last.get('steps')} steps ({events or 'no decisions'})")
    return "\n".join(out)


def write_table3(cfg, out, summary):
    """out/table3.md from summary["table3"] and summary["srm_arbitrary"]."""
    t3, sp = summary["table3"], cfg["split"]
    lines = [f"# Table 3: the three perception heads (config `{cfg['name']}`)", "",
             f"Spatially disjoint split (collect.head_splits): whole {sp['block']} m floor blocks (PRM, SRM: whole stations "
             f"and corridor segments; 3RM: a floor block and a {360 // sp['sectors']['rrm']} degree yaw sector, since its classes "
             f"are single places) go to train / val / test ({sp['train']:.0%} / {sp['val']:.0%} / rest of each class's units), "
             f"then every training image within {sp['gap_m']} m and {sp['gap_deg']} degrees of a val or test image is dropped. "
             "The SRM trains and is tested on its own stations (the paper's SRM collection). Heads: train split only, the "
             "epoch of best validation accuracy (work/heads_eval.npz); the closed loop drives with heads fitted the same way on "
             "all images (work/heads.npz).",
             f"Frozen EfficientNet-{cfg.get('network', efficientnet.DEFAULT_NETWORK).capitalize()} features, pooling `{cfg['features']}` (mean: "
             "1280-d; halves: left and right halves pooled apart, 2560-d; layout: halves + column and row means of the "
             "stride-16 and stride-8 maps, 5632-d at 128 x 128 for Lite0, 6016-d for Lite2) here; Inception-V3 (2048-d "
             "global pool) in the paper.", "",
             "| model | output nodes | images (train / val / test / in the gap) | test classes | accuracy % | balanced accuracy % "
             "| majority-class baseline: accuracy / balanced % | images (paper) | test (paper) | accuracy % (paper) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for h in HEADS:
        nodes, pi, pt, pa = PAPER_TABLE3[h]
        r = t3[h]
        gap = r["images"] - r["train"] - r["val"] - r["test"]
        lines.append(f"| {TITLES[h]} | {nodes} | {r['train']} / {r['val']} / {r['test']} / {gap} | {r['classes_in_test']} | "
                     f"{100 * r['accuracy']:.1f} | {100 * r['balanced_accuracy']:.1f} | {100 * r['majority_accuracy']:.1f} / "
                     f"{100 * r['majority_balanced']:.1f} | {pi} | {pt} | {pa} |")
    sa = summary["srm_arbitrary"]
    lines += ["", "SRM on the PRM and 3RM collections' poses (arbitrary poses, none within the gap of an SRM training pose); "
              "near a bin edge = the Table 1 state changes when the pose moves 5 cm or turns 3 degrees:", "",
              "| poses | images | SRM accuracy % |", "|---|---|---|"]
    lines += [f"| {name.replace('_', ' ')} | {v['images']} | {100 * v['accuracy']:.1f} |" for name, v in sa.items()]
    lines += ["", "Confusion matrices: " + ", ".join(f"`confusion_{h}.png`" for h in HEADS) + "."]
    write_text(os.path.join(out, "table3.md"), "\n".join(lines) + "\n")


def write_reports(cfg, out, summary, r4, r10, variant_rows):
    """out/table3.md and out/navigation.md."""
    write_table3(cfg, out, summary)
    s4, s10 = summary["table4"], summary["figure10"]
    text = [f"# Closed-loop navigation (config `{cfg['name']}`)", "",
            "The controller sees only the camera image (three heads on frozen features); actuation noise "
            f"{cfg['robot']['noise_scale']:.0%} per velocity component plus {cfg['robot']['noise_yaw']} rad/step yaw; "
            f"start jitter {cfg['start_jitter']['xy']} m / {cfg['start_jitter']['yaw_deg']} deg.", "",
            "| experiment | episodes | success | success rate | path / shortest (successes) | collisions / episode | paper |",
            "|---|---|---|---|---|---|---|",
            f"| Table 4: corridor -> room, 9 starts x {cfg['collect']['seeds']} seeds | {s4['episodes']} | {s4['success']} | "
            f"{100 * s4['success_rate']:.0f}% | {s4['path_ratio']:.2f} | {s4['collisions']:.1f} | 9/9 reached (one run each, no numbers) |",
            f"| Figure 10: Room 1 -> 2 -> 3 -> 4 x {cfg['collect']['seeds']} seeds | {s10['episodes']} | {s10['success']} | "
            f"{100 * s10['success_rate']:.0f}% | {s10['path_ratio']:.2f} | {s10['collisions']:.1f} | reached all three (one run) |"]
    for name, o in summary["oracle"].items():
        text.append(f"| {name} with oracle perception (ground-truth labels, same controller and noise) | {o['episodes']} | "
                    f"{o['success']} | {100 * o['success_rate']:.0f}% | {o['path_ratio']:.2f} | {o['collisions']:.1f} | - |")
    for row, _ in variant_rows:
        if "table4" not in row:
            continue
        v4, v10 = row["table4"], row["figure10"]
        text.append(f"| unseen variant {row['variant']}: Table 4 | {v4['episodes']} | {v4['success']} | {100 * v4['success_rate']:.0f}% | "
                    f"{v4['path_ratio']:.2f} | {v4['collisions']:.1f} | not run in the paper |")
        text.append(f"| unseen variant {row['variant']}: Figure 10 | {v10['episodes']} | {v10['success']} | {100 * v10['success_rate']:.0f}% | "
                    f"{v10['path_ratio']:.2f} | {v10['collisions']:.1f} | not run in the paper |")
    if variant_rows:
        text += ["", "Head accuracy on the unseen variants (all their images held out):", "",
                 "| variant | PRM % (balanced) | 3RM % (balanced) | SRM % (balanced) |", "|---|---|---|---|"]
        for row, _ in variant_rows:
            a, ba = row["accuracy"], row["balanced_accuracy"]
            text.append(f"| {row['variant']} | " + " | ".join(f"{100 * a[h]:.1f} ({100 * ba[h]:.1f})" for h in HEADS) + " |")
    text += ["", "Figures: `table4_trajectories.png`, `table4_start_views.png` (the camera's first image per start, "
             "the paper's Table 4 column), `figure10_trajectories.png`"
             + "".join(f", `variant{row['variant']}_trajectories.png`" for row, _ in variant_rows if "table4" in row) + ".",
             "", "## Table 4 runs", "", results_table(r4), "", "## Figure 10 runs", "", results_table(r10)]
    fails = failures(r4 + r10 + [r for _, rs in variant_rows for r in rs])
    text += ["", "## Failures (last decisions before the stop)", "", fails or "none"]
    write_text(os.path.join(out, "navigation.md"), "\n".join(text) + "\n")


def validation_markdown(cfg: dict, tasks: list, rows: list) -> str:
    """rows: [(control override, summary, results)] of `experiment.validate`."""
    val = cfg["validation"]
    text = [f"# Validation runs (config `{cfg['name']}`): controller settings chosen here, not on the test runs", "",
            f"Table 4 protocol towards Rooms {', '.join(map(str, val['rooms']))} (the test runs go to Room {cfg['runs']['table4_room']}), "
            f"start-jitter seed {val['seed']}, {len(tasks)} episodes a setting.", "",
            "| control override | success | path / shortest | collisions / episode | stopped short (in C) |", "|---|---|---|---|---|"]
    for over, sm, res in rows:
        short = sum(1 for r in res if not r["success"] and r["legs"] and r["legs"][-1]["stopped_in"] == "C"
                    and r["legs"][-1]["steps"] < cfg["collect"]["max_steps"])
        text.append(f"| {over} | {sm['success']}/{sm['episodes']} | {sm['path_ratio']:.2f} | {sm['collisions']:.1f} | {short} |")
    text += ["", "## Failures", "", failures([r for _, _, res in rows for r in res]) or "none"]
    return "\n".join(text) + "\n"


def validation_heads_markdown(cfg: dict, rows: list) -> str:
    """rows: [(override, {head: {"val", "accuracy", "balanced_accuracy"}})] of `experiment.validate_heads` (the heads
    compared: those of the first row)."""
    compared = [h for h in HEADS if rows and h in rows[0][1]]
    text = [f"# Head settings chosen on the validation split (config `{cfg['name']}`)", "",
            "Heads fitted on each head's train split, scored on its validation split (spatially disjoint, "
            "collect.head_splits); the test split is not read. Defaults: "
            f"features `{cfg['features']}`, relu_logits {cfg['heads']['relu_logits']}, weight_decay {cfg['heads']['weight_decay']}.", "",
            "| override | " + " | ".join(f"{TITLES[h]} val accuracy % (balanced)" for h in compared) + " |",
            "|---|" + "---|" * len(compared)]
    for over, row in rows:
        text.append(f"| {over or 'defaults'} | " + " | ".join(
            f"{100 * row[h]['accuracy']:.1f} ({100 * row[h]['balanced_accuracy']:.1f}), n = {row[h]['val']} "
            f"(trained on {row[h]['train']})" for h in compared) + " |")
    return "\n".join(text) + "\n"
