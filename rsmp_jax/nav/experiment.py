"""The navigation experiments end to end: collect -> train -> run, and their reports.

    collect(cfg, work)   renders the three protocols in the base building (and a held-out set in
                         each unseen variant), extracts frozen features -> work/dataset.npz, work/variant<k>.npz
    train(cfg, work)     fits the PRM, 3RM and SRM heads on the train split -> work/heads.npz
    validate(cfg, work, out)  controller settings compared on validation runs (another room, other seeds) -> out/validation.md
    run(cfg, work, out)  Table 3 (accuracies), Table 4 (nine corridor starts), Figure 10 (Room
                         1 -> 2 -> 3 -> 4), the same on the variants -> out/*.md, out/*.png, out/results.json

`cfg` is experiments/nav.py get_config(name); `work` a data folder; `out` the results folder.
Every file is written to a temporary name and renamed.
"""

import json
import os

import jax
import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, collect as col, efficientnet, heads, regions, robot
from rsmp_jax.nav.regions import SRM_NAMES, lane_frame, prm_names, rrm_names

HEADS = ("prm", "rrm", "srm")
TITLES = {"prm": "PRM", "rrm": "3RM", "srm": "SRM"}
PAPER_TABLE3 = {"prm": (9, 74600, 7460, 96.8), "rrm": (21, 83750, 8375, 94.2), "srm": (9, 136580, 13658, 96.5)}


def environment(building_cfg: dict, cfg: dict) -> dict:
    """Building, its Scene and palette, the robot's world and a batch renderer poses -> RGB."""
    from rsmp_jax.sim.materials import PALETTE
    from rsmp_jax.sim.render import Camera, render_arrays, render_fn

    b = bld.make_building(building_cfg)
    scene = bld.to_scene(b)
    cam = cfg["camera"]
    camera = Camera(width=cam["width"], height=cam["height"], hfov=np.deg2rad(cam["hfov_deg"]),
                    height_m=cam["height_m"], max_depth=cam["max_depth"])
    fn = render_fn(camera, float(scene.resolution))
    arrays = render_arrays(scene)
    pal = {k: jax.numpy.asarray(v) for k, v in bld.palette(b, PALETTE).items()}
    lighting = jax.numpy.float32(b.lighting)

    def render_rgb(poses):
        return fn(arrays, jax.numpy.asarray(poses, jax.numpy.float32), lighting, pal)["rgb"]

    return {"building": b, "scene": scene, "grid": bld.rasterise(b), "render": render_rgb,
            "world": robot.make_world(bld.rasterise(b), cfg["robot"]["radius"])}


def variant_configs(cfg: dict) -> list:
    return [bld.variant(cfg["building"], 1000 + k) for k in range(cfg["collect"]["variants"])]


def _atomic_npz(path, **arrays):
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def _atomic_text(path, text):
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _collect_one(env, cfg, params, seed, sizes, desc):
    b = env["building"]
    poses, protocol = col.collect_poses(b, env["world"], sizes, cfg["jitter"], seed)
    labels = col.label_poses(b, poses)
    feats = col.extract_features(params, env["render"], poses, cfg["collect"]["batch"], cfg["features"], desc=desc)
    split = col.split_by_position(poses, (cfg["split"]["train"], cfg["split"]["val"]), cfg["split"]["seed"])
    arrays = dict(features=feats, poses=poses, protocol=protocol, split=split, **labels)
    return arrays, col.meta_for(params, cfg["features"], cfg["camera"], b)


def collect(cfg: dict, work: str, params=None) -> dict:
    """Render and featurise the datasets; returns {file name: image count}."""
    os.makedirs(work, exist_ok=True)
    params = params or efficientnet.load_params(cfg.get("weights"))
    counts = {}
    env = environment(cfg["building"], cfg)
    arrays, meta = _collect_one(env, cfg, params, cfg["seed"], cfg["collect"], "collect base building")
    col.save_dataset(os.path.join(work, "dataset.npz"), arrays, meta)
    counts["dataset.npz"] = len(arrays["poses"])
    small = cfg["collect"]["variant"]
    for k, vcfg in enumerate(variant_configs(cfg)):
        venv = environment(vcfg, cfg)
        arrays, meta = _collect_one(venv, cfg, params, cfg["seed"] + 1 + k, small, f"collect variant {k}")
        arrays["split"] = np.full(len(arrays["poses"]), 2)  # all held out
        col.save_dataset(os.path.join(work, f"variant{k}.npz"), arrays, meta)
        counts[f"variant{k}.npz"] = len(arrays["poses"])
    return counts


def _subset(arrays, head, split):
    keep = (arrays[head] >= 0) & (arrays["split"] == split)
    return arrays["features"][keep], arrays[head][keep]


def train(cfg: dict, work: str, params=None) -> dict:
    """Fit the three heads on the cached features; saves work/heads.npz; returns the logs."""
    params = params or efficientnet.load_params(cfg.get("weights"))
    arrays, meta = col.load_dataset(os.path.join(work, "dataset.npz"), params, cfg["features"])
    key = jax.random.PRNGKey(cfg["seed"])
    out, logs = {}, {}
    for k, head in enumerate(HEADS):
        x, y = _subset(arrays, head, 0)
        if len(y) == 0:
            raise UserError(f"{work}/dataset.npz: no training images for the {TITLES[head]}")
        p = heads.init(jax.random.fold_in(key, 2 * k), x, len(meta["names"][head]))
        p, logs[head] = heads.fit(p, jax.random.fold_in(key, 2 * k + 1), (x, y), _subset(arrays, head, 1), cfg["heads"])
        for path, leaf in jax.tree_util.tree_flatten_with_path(p)[0]:
            out["/".join([head] + [str(getattr(q, "key", q)) for q in path])] = np.asarray(leaf)
    _atomic_npz(os.path.join(work, "heads.npz"), meta=np.array(json.dumps(dict(meta, logs=logs))), **out)
    return logs


def load_heads(work: str, params, pooling: str) -> tuple:
    path = os.path.join(work, "heads.npz")
    if not os.path.isfile(path):
        raise UserError(f"{path}: trained heads not found (run `rsmp nav train` first)")
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        tree = {}
        for name in z.files:
            if name == "meta":
                continue
            head, group, leaf = name.split("/")
            tree.setdefault(head, {}).setdefault(group, {})[leaf] = jax.numpy.asarray(z[name])
    if meta.get("weights") != efficientnet.weights_digest(params) or meta.get("network") != efficientnet.fingerprint(pooling):
        raise UserError(f"{path}: heads were trained on features of another network; re-run `rsmp nav train`")
    return tree, meta


# ---------------------------------------------------------------- tasks

def table4_tasks(b: bld.Building, cfg: dict, seeds: int, room: int = None, seed: int = None) -> list:
    """The nine corridor starts of Table 4 (Table 1 states), facing along the corridor towards the
    target room's door (default runs.table4_room), `approach` m away, with seeded start jitter."""
    run = cfg["runs"]
    target = b.room(run["table4_room"] if room is None else room)
    seed = cfg["seed"] if seed is None else seed
    lane = b.corridor
    x0, x1 = lane.start[0] + 0.5, lane.end[0] - 0.5
    from_east = (x1 - target.door_x) >= (target.door_x - x0)
    x = min(target.door_x + run["approach"], x1) if from_east else max(target.door_x - run["approach"], x0)
    d_yaw = np.pi if from_east else 0.0
    normal_y = -1.0 if from_east else 1.0  # the robot's left, in world y
    tasks = []
    for state in SRM_NAMES:
        e = {"L": run["offset"], "C": 0.0, "R": -run["offset"]}[state[1]]
        phi = {"L": np.deg2rad(run["yaw_deg"]), "C": 0.0, "R": -np.deg2rad(run["yaw_deg"])}[state[3]]
        for s in range(seeds):
            rng = np.random.default_rng([seed, s, SRM_NAMES.index(state)])
            jx, jy = rng.normal(0, cfg["start_jitter"]["xy"], 2)
            jyaw = rng.normal(0, np.deg2rad(cfg["start_jitter"]["yaw_deg"]))
            pose = (x + jx, lane.start[1] + normal_y * e + jy, regions.wrap(d_yaw + phi + jyaw))
            tasks.append(closed_loop.Task(state, tuple(map(float, pose)), (target.aisle_a.name,), 100 * s + len(tasks)))
    return tasks


def figure10_tasks(b: bld.Building, cfg: dict, seeds: int) -> list:
    """Room 1 -> 2 -> 3 -> 4: start in Room 1's doorway aisle facing the corridor."""
    r1 = b.room(1)
    tasks = []
    for s in range(seeds):
        rng = np.random.default_rng([cfg["seed"], s, 99])
        jx, jy = rng.normal(0, cfg["start_jitter"]["xy"], 2)
        jyaw = rng.normal(0, np.deg2rad(cfg["start_jitter"]["yaw_deg"]))
        y = r1.door_y + r1.side * cfg["runs"]["room_start_depth"]
        pose = (r1.door_x + jx, y + jy, float(regions.wrap(-r1.side * np.pi / 2 + jyaw)))
        tasks.append(closed_loop.Task("R1->R2->R3->R4", tuple(map(float, pose)),
                                      tuple(b.room(k).aisle_a.name for k in (2, 3, 4)), 7000 + s))
    return tasks


# ---------------------------------------------------------------- reports

def _accuracy_rows(arrays, head_params, relu_logits, split):
    rows = {}
    for head in HEADS:
        x, y = _subset(arrays, head, split)
        rows[head] = (int((arrays[head] >= 0).sum()), len(y), heads.accuracy(head_params[head], (x, y), relu_logits))
    return rows


def _summary(results):
    ok = [r for r in results if r["success"]]
    ratio = [r["path_length"] / r["shortest"] for r in ok if r["shortest"] > 0]
    return {"episodes": len(results), "success": len(ok), "success_rate": len(ok) / max(1, len(results)),
            "path_ratio": float(np.mean(ratio)) if ratio else float("nan"),
            "collisions": float(np.mean([r["collisions"] for r in results])) if results else float("nan"),
            "steps": float(np.mean([r["steps"] for r in results])) if results else float("nan")}


def _plot(results, env, path, title, zoom=None):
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
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _start_views(env, tasks, path):
    """Table 4's "images observed by the robot's camera": the first frame of each start state."""
    import cv2

    first = {}
    for t in tasks:
        first.setdefault(t.name, t.start)
    rgb = np.asarray(env["render"](np.array(list(first.values()))))
    tiles = [cv2.putText(np.array(img), name, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1)
             for name, img in zip(first, rgb)]
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    cv2.imwrite(f"{path}.tmp.png", np.concatenate(rows, axis=0)[:, :, ::-1])
    os.replace(f"{path}.tmp.png", path)


def _results_table(results):
    lines = ["| task | seed | success | goals reached | path (m) | shortest (m) | ratio | collisions | steps |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        got = sum(l["reached"] for l in r["legs"])
        ratio = r["path_length"] / r["shortest"] if r["success"] and r["shortest"] > 0 else float("nan")
        lines.append(f"| {r['task']} | {r['seed']} | {'yes' if r['success'] else 'no'} | {got}/{len(r['goals'])} | "
                     f"{r['path_length']:.2f} | {r['shortest']:.2f} | {ratio:.2f} | {r['collisions']} | {r['steps']} |")
    return "\n".join(lines)


def _failures(results):
    out = []
    for r in results:
        if r["success"]:
            continue
        last = r["legs"][-1] if r["legs"] else {}
        events = "; ".join(f"t{t}: {e}" for t, e in last.get("events", [])[-4:])
        out.append(f"- {r['task']} seed {r['seed']}: goal {last.get('goal')} not reached, stopped in "
                   f"{last.get('stopped_in')} after {last.get('steps')} steps ({events or 'no decisions'})")
    return "\n".join(out)


def _loop_setup(cfg, work, params):
    head_params, meta = load_heads(work, params, cfg["features"])
    models = {"features": params, "heads": head_params}
    loop_cfg = dict(control=cfg["control"], robot=cfg["robot"], relu_logits=cfg["heads"]["relu_logits"],
                    max_steps=cfg["collect"]["max_steps"], batch=cfg["collect"]["batch"], pooling=cfg["features"])
    return models, meta, loop_cfg


def validate(cfg: dict, work: str, out: str, params=None) -> list:
    """Choose controller settings on validation runs, never on the test runs: the Table 4 protocol
    towards other rooms (cfg["validation"]["rooms"]) with other seeds, once per candidate override
    of cfg["control"] in cfg["validation"]["control"]; writes out/validation.md, returns the rows."""
    params = params or efficientnet.load_params(cfg.get("weights"))
    models, meta, loop_cfg = _loop_setup(cfg, work, params)
    val = cfg["validation"]
    env = environment(cfg["building"], cfg)
    tasks = [t for room in val["rooms"] for t in table4_tasks(env["building"], cfg, val["seeds"], room=room, seed=val["seed"])]
    perceive = closed_loop.image_perception(env["render"], models, loop_cfg)
    rows = []
    for over in val["control"]:
        res = closed_loop.run(tasks, env, perceive, meta["names"], dict(loop_cfg, control=dict(cfg["control"], **over)),
                              desc=f"validation {over}")
        rows.append((over, _summary(res), res))
    os.makedirs(out, exist_ok=True)
    text = [f"# Validation runs (config `{cfg['name']}`): controller settings chosen here, not on the test runs", "",
            f"Table 4 protocol towards Rooms {', '.join(map(str, val['rooms']))} (the test runs go to Room {cfg['runs']['table4_room']}), "
            f"start-jitter seed {val['seed']}, {len(tasks)} episodes a setting.", "",
            "| control override | success | path / shortest | collisions / episode | stopped short (in C) |", "|---|---|---|---|---|"]
    for over, sm, res in rows:
        short = sum(1 for r in res if not r["success"] and r["legs"] and r["legs"][-1]["stopped_in"] == "C"
                    and r["legs"][-1]["steps"] < cfg["collect"]["max_steps"])
        text.append(f"| {over} | {sm['success']}/{sm['episodes']} | {sm['path_ratio']:.2f} | {sm['collisions']:.1f} | {short} |")
    text += ["", "## Failures", "", _failures([r for _, _, res in rows for r in res]) or "none"]
    _atomic_text(os.path.join(out, "validation.md"), "\n".join(text) + "\n")
    return [(over, sm) for over, sm, _ in rows]


def run(cfg: dict, work: str, out: str, params=None) -> dict:
    """Closed-loop experiments and all reports; returns the summary dict (also out/results.json)."""
    params = params or efficientnet.load_params(cfg.get("weights"))
    models, meta, loop_cfg = _loop_setup(cfg, work, params)
    head_params, relu = models["heads"], cfg["heads"]["relu_logits"]
    arrays, _ = col.load_dataset(os.path.join(work, "dataset.npz"), params, cfg["features"])
    os.makedirs(out, exist_ok=True)
    seeds = cfg["collect"]["seeds"]
    summary = {"config": cfg["name"], "table3": {}, "table4": {}, "figure10": {}, "variants": []}

    table3 = _accuracy_rows(arrays, head_params, relu, 2)
    summary["table3"] = {h: {"images": v[0], "test": v[1], "accuracy": v[2]} for h, v in table3.items()}

    env = environment(cfg["building"], cfg)
    t4 = table4_tasks(env["building"], cfg, seeds)
    f10 = figure10_tasks(env["building"], cfg, seeds)
    res = closed_loop.run(t4 + f10, env, closed_loop.image_perception(env["render"], models, loop_cfg), meta["names"],
                          loop_cfg, desc="closed loop, base building")
    oracle = closed_loop.run(t4 + f10, env, closed_loop.oracle_perception(env["building"]), meta["names"], loop_cfg)
    summary["oracle"] = {"table4": _summary(oracle[:len(t4)]), "figure10": _summary(oracle[len(t4):])}
    r4, r10 = res[:len(t4)], res[len(t4):]
    summary["table4"], summary["figure10"] = _summary(r4), _summary(r10)
    b = env["building"]
    tr = b.room(cfg["runs"]["table4_room"])
    zoom = (min(tr.door_x, tr.door_x + cfg["runs"]["approach"]) - 5.5, min(tr.interior[1], b.corridor.rect()[1]) - 0.5,
            tr.door_x + 5.5, max(tr.interior[3], b.corridor.rect()[3]) + 0.5)
    _plot(r4, env, os.path.join(out, "table4_trajectories.png"), "Table 4: corridor -> room, nine start states", zoom)
    _plot(r10, env, os.path.join(out, "figure10_trajectories.png"), "Figure 10: Room 1 -> 2 -> 3 -> 4")
    _start_views(env, t4, os.path.join(out, "table4_start_views.png"))
    _plot([], env, os.path.join(out, "building.png"), "The building: lanes (dotted), rotation recognition region centres (+)")

    variant_rows = []
    for k, vcfg in enumerate(variant_configs(cfg)):
        path = os.path.join(work, f"variant{k}.npz")
        varrays, _ = col.load_dataset(path, params, cfg["features"])
        acc = _accuracy_rows(varrays, head_params, relu, 2)
        row = {"variant": k, "accuracy": {h: v[2] for h, v in acc.items()}, "test_images": {h: v[1] for h, v in acc.items()}}
        vres = []
        if cfg["collect"]["variant_loop"]:
            venv = environment(vcfg, cfg)
            vt4 = table4_tasks(venv["building"], cfg, seeds)
            vf10 = figure10_tasks(venv["building"], cfg, seeds)
            vres = closed_loop.run(vt4 + vf10, venv, closed_loop.image_perception(venv["render"], models, loop_cfg),
                                   meta["names"], loop_cfg, desc=f"closed loop, variant {k}")
            _plot(vres, venv, os.path.join(out, f"variant{k}_trajectories.png"), f"Unseen variant {k}: Table 4 starts + Room 1 -> 4")
            row.update(table4=_summary(vres[:len(vt4)]), figure10=_summary(vres[len(vt4):]))
        summary["variants"].append(row)
        variant_rows.append((row, vres))

    _write_reports(cfg, out, summary, r4, r10, variant_rows)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "trajectory"} for r in rs]
    _atomic_text(os.path.join(out, "results.json"), json.dumps(
        dict(summary, table4_runs=strip(r4), figure10_runs=strip(r10)), indent=1, default=float))
    return summary


def _write_reports(cfg, out, summary, r4, r10, variant_rows):
    t3 = summary["table3"]
    lines = [f"# Table 3: the three perception heads (config `{cfg['name']}`)", "",
             "Test split = whole 0.25 m floor cells never seen in training (80/10/10 of the cells).",
             f"Frozen EfficientNet-Lite0 features, pooling `{cfg['features']}` (mean: 1280-d; halves: left and right "
             "halves pooled apart, 2560-d; layout: halves + column and row means of the stride-16 and stride-8 maps, "
             "5632-d at 128 x 128) here; Inception-V3 (2048-d global pool) in the paper.", "",
             "| model | output nodes | images (ours) | test images (ours) | accuracy % (ours) | images (paper) | test (paper) | accuracy % (paper) |",
             "|---|---|---|---|---|---|---|---|"]
    for h in HEADS:
        nodes, pi, pt, pa = PAPER_TABLE3[h]
        lines.append(f"| {TITLES[h]} | {nodes} | {t3[h]['images']} | {t3[h]['test']} | {100 * t3[h]['accuracy']:.1f} | {pi} | {pt} | {pa} |")
    _atomic_text(os.path.join(out, "table3.md"), "\n".join(lines) + "\n")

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
                 "| variant | PRM % | 3RM % | SRM % |", "|---|---|---|---|"]
        for row, _ in variant_rows:
            a = row["accuracy"]
            text.append(f"| {row['variant']} | {100 * a['prm']:.1f} | {100 * a['rrm']:.1f} | {100 * a['srm']:.1f} |")
    text += ["", "Figures: `table4_trajectories.png`, `table4_start_views.png` (the camera's first image per start, "
             "the paper's Table 4 column), `figure10_trajectories.png`"
             + "".join(f", `variant{row['variant']}_trajectories.png`" for row, _ in variant_rows if "table4" in row) + ".",
             "", "## Table 4 runs", "", _results_table(r4), "", "## Figure 10 runs", "", _results_table(r10)]
    fails = _failures(r4 + r10 + [r for _, rs in variant_rows for r in rs])
    text += ["", "## Failures (last decisions before the stop)", "", fails or "none"]
    _atomic_text(os.path.join(out, "navigation.md"), "\n".join(text) + "\n")
