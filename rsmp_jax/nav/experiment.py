"""The navigation experiments end to end: collect -> train -> validate -> run (reports: nav/reports.py).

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
from rsmp_jax.files import write_npz, write_text
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, efficientnet, heads, reports, robot
from rsmp_jax.nav import collect as col
from rsmp_jax.nav.reports import HEADS, TITLES
from rsmp_jax.nav.tasks import figure10_tasks, table4_tasks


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
    write_npz(os.path.join(work, "heads.npz"), dict(meta=np.array(json.dumps(dict(meta, logs=logs))), **out))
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


def _accuracy_rows(arrays, head_params, relu_logits, split):
    rows = {}
    for head in HEADS:
        x, y = _subset(arrays, head, split)
        rows[head] = (int((arrays[head] >= 0).sum()), len(y), heads.accuracy(head_params[head], (x, y), relu_logits))
    return rows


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
        rows.append((over, reports.summary(res), res))
    os.makedirs(out, exist_ok=True)
    write_text(os.path.join(out, "validation.md"), reports.validation_markdown(cfg, tasks, rows))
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
    summary["oracle"] = {"table4": reports.summary(oracle[:len(t4)]), "figure10": reports.summary(oracle[len(t4):])}
    r4, r10 = res[:len(t4)], res[len(t4):]
    summary["table4"], summary["figure10"] = reports.summary(r4), reports.summary(r10)
    b = env["building"]
    tr = b.room(cfg["runs"]["table4_room"])
    zoom = (min(tr.door_x, tr.door_x + cfg["runs"]["approach"]) - 5.5, min(tr.interior[1], b.corridor.rect()[1]) - 0.5,
            tr.door_x + 5.5, max(tr.interior[3], b.corridor.rect()[3]) + 0.5)
    reports.plot_trajectories(r4, env, os.path.join(out, "table4_trajectories.png"), "Table 4: corridor -> room, nine start states", zoom)
    reports.plot_trajectories(r10, env, os.path.join(out, "figure10_trajectories.png"), "Figure 10: Room 1 -> 2 -> 3 -> 4")
    reports.start_views(env, t4, os.path.join(out, "table4_start_views.png"))
    reports.plot_trajectories([], env, os.path.join(out, "building.png"), "The building: lanes (dotted), rotation recognition region centres (+)")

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
            reports.plot_trajectories(vres, venv, os.path.join(out, f"variant{k}_trajectories.png"), f"Unseen variant {k}: Table 4 starts + Room 1 -> 4")
            row.update(table4=reports.summary(vres[:len(vt4)]), figure10=reports.summary(vres[len(vt4):]))
        summary["variants"].append(row)
        variant_rows.append((row, vres))

    reports.write_reports(cfg, out, summary, r4, r10, variant_rows)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "trajectory"} for r in rs]
    write_text(os.path.join(out, "results.json"), json.dumps(
        dict(summary, table4_runs=strip(r4), figure10_runs=strip(r10)), indent=1, default=float))
    return summary


