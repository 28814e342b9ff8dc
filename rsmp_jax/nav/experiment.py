"""The navigation experiments end to end: collect -> train -> validate -> run (reports: nav/reports.py).

    collect(cfg, work)   renders the three protocols in the base building (and a held-out set in
                         each unseen variant), extracts frozen features -> work/dataset.npz, work/variant<k>.npz
    train(cfg, work)     fits the PRM, 3RM and SRM heads on each head's train split -> work/heads_eval.npz
                         (Table 3), and on all images -> work/heads.npz (the closed loop)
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
from rsmp_jax.nav import closed_loop, efficientnet, heads, regions, reports, robot, topology
from rsmp_jax.nav import collect as col
from rsmp_jax.nav.reports import HEADS, TITLES
from rsmp_jax.nav.tasks import figure10_tasks, table4_tasks


def environment(building_cfg: dict, cfg: dict) -> dict:
    """Building, its Scene and palette, the robot's world, a batch renderer poses -> RGB and the
    planner's topology (cfg["topology"], a user's JSON file, or built from the building)."""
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

    graph = topology.load_topology(cfg["topology"]) if cfg.get("topology") else topology.build_graph(b)
    return {"building": b, "scene": scene, "grid": bld.rasterise(b), "render": render_rgb, "graph": graph,
            "world": robot.make_world(bld.rasterise(b), cfg["robot"]["radius"])}


def feature_params(cfg: dict) -> dict:
    """The frozen feature network's params: cfg["network"] (default Lite0) from cfg["weights"] or its pip package."""
    return efficientnet.load_params(cfg.get("weights"), cfg.get("network", efficientnet.DEFAULT_NETWORK))


def variant_configs(cfg: dict) -> list:
    return [bld.variant(cfg["building"], 1000 + k) for k in range(cfg["collect"]["variants"])]


def _collect_one(env, cfg, params, seed, sizes, desc):
    b = env["building"]
    poses, protocol = col.collect_poses(b, env["world"], sizes, cfg["jitter"], seed)
    labels = col.label_poses(b, poses)
    feats = col.extract_features(params, env["render"], poses, cfg["collect"]["batch"], cfg["features"], desc=desc)
    arrays = dict(features=feats, poses=poses, protocol=protocol, **labels)
    if sizes.get("srm_mirror"):  # the SRM collection's views flipped left-right (heads.mirror trains on them)
        idx = np.flatnonzero((protocol == 2) & (labels["srm"] >= 0))
        arrays["mirror_index"] = idx
        arrays["mirror_features"] = col.extract_features(params, lambda p: env["render"](p)[:, :, ::-1], poses[idx],
                                                         cfg["collect"]["batch"], cfg["features"], desc=f"{desc}, SRM mirrored")
    return arrays, col.meta_for(params, cfg["features"], cfg["camera"], b)


def collect(cfg: dict, work: str, params=None) -> dict:
    """Render and featurise the datasets; returns {file name: image count}."""
    os.makedirs(work, exist_ok=True)
    params = params or feature_params(cfg)
    counts = {}
    env = environment(cfg["building"], cfg)
    arrays, meta = _collect_one(env, cfg, params, cfg["seed"], cfg["collect"], "collect base building")
    col.save_dataset(os.path.join(work, "dataset.npz"), arrays, meta)
    counts["dataset.npz"] = len(arrays["poses"])
    small = cfg["collect"]["variant"]
    for k, vcfg in enumerate(variant_configs(cfg)):
        venv = environment(vcfg, cfg)
        arrays, meta = _collect_one(venv, cfg, params, cfg["seed"] + 1 + k, small, f"collect variant {k}")
        col.save_dataset(os.path.join(work, f"variant{k}.npz"), arrays, meta)
        counts[f"variant{k}.npz"] = len(arrays["poses"])
    return counts


def _subset(arrays, splits, head, split):
    keep = splits[head] == split
    return arrays["features"][keep], arrays[head][keep]


def _labelled_mask(arrays, head, protocols=(0, 1, 2)) -> np.ndarray:
    """(N,) bool: the images of `protocols` where the head's label is defined."""
    return (arrays[head] >= 0) & np.isin(arrays["protocol"], protocols)


def _labelled(arrays, head, protocols=(0, 1, 2)):
    keep = _labelled_mask(arrays, head, protocols)
    return arrays["features"][keep], arrays[head][keep]


def _fit_rows(arrays: dict, head: str, keep: np.ndarray, hcfg: dict) -> tuple:
    """(features, labels) a head fits on: the images `keep` (N,) bool and, for the SRM with
    hcfg["mirror"], the left-right mirrored views of those same images (collect.srm_mirror),
    labelled regions.mirror_state; held-out images' mirrors never enter. hcfg["train_fraction"] f < 1
    keeps a seeded random f of the `keep` images (nested: a smaller f keeps a subset of a larger one's),
    for learning curves on validation."""
    if hcfg.get("train_fraction", 1.0) < 1.0:
        keep = keep & (np.random.default_rng(0).random(len(keep)) < hcfg["train_fraction"])
    x, y = arrays["features"][keep], arrays[head][keep]
    if head != "srm" or not hcfg.get("mirror"):
        return x, y
    if "mirror_features" not in arrays:
        raise UserError("heads.mirror needs the mirrored SRM views in the feature cache: set collect.srm_mirror "
                        "and re-run `rsmp nav collect`")
    rows = keep[arrays["mirror_index"]]
    return (np.concatenate([x, arrays["mirror_features"][rows]]),
            np.concatenate([y, regions.mirror_state(arrays["srm"][arrays["mirror_index"][rows]])]))


def splits_of(arrays: dict, cfg: dict) -> dict:
    """The spatially disjoint per-head splits of a dataset (collect.head_splits)."""
    return col.head_splits(arrays, cfg["split"], cfg["heads"]["protocols"])


def _save_heads(path, tree, meta):
    out = {}
    for head, p in tree.items():
        for keys, leaf in jax.tree_util.tree_flatten_with_path(p)[0]:
            out["/".join([head] + [str(getattr(q, "key", q)) for q in keys])] = np.asarray(leaf)
    write_npz(path, dict(meta=np.array(json.dumps(meta)), **out))


def base_dataset(cfg: dict, work: str, params) -> tuple:
    """-> (arrays, meta) of work/dataset.npz with features of pooling cfg["features"]: sliced
    (pooled_view) from a cache of pooling cfg["cache_features"] where the config names one (a
    `layout4` cache holds `layout`, `halves` and `mean`), else the cache's own."""
    source = cfg.get("cache_features", cfg["features"])
    arrays, meta = col.load_dataset(os.path.join(work, "dataset.npz"), params, source)
    if source == cfg["features"]:
        return arrays, meta
    return (_pooled_arrays(arrays, source, cfg["features"], cfg),
            dict(meta, network=efficientnet.fingerprint(efficientnet.network_of(params), cfg["features"])))


def _pooled_arrays(arrays: dict, source: str, pooling: str, cfg: dict) -> dict:
    """`arrays` with its features (and mirrored SRM features) in pooling `pooling` (pooled_view)."""
    size, network = (cfg["camera"]["width"], cfg["camera"]["height"]), cfg.get("network", efficientnet.DEFAULT_NETWORK)
    return dict(arrays, features=pooled_view(arrays["features"], source, pooling, size, network),
                **({"mirror_features": pooled_view(arrays["mirror_features"], source, pooling, size, network)}
                   if "mirror_features" in arrays else {}))


def train(cfg: dict, work: str, params=None) -> dict:
    """Fit the three heads on the cached features: work/heads_eval.npz on each head's train split
    (best validation accuracy; Table 3 tests these), work/heads.npz with the same settings on all
    of the head's images (the heads the robot drives with). Returns the evaluation fits' logs."""
    params = params or feature_params(cfg)
    arrays, meta = base_dataset(cfg, work, params)
    splits = splits_of(arrays, cfg)
    key = jax.random.PRNGKey(cfg["seed"])
    evaluation, deployed, logs = {}, {}, {}
    for k, head in enumerate(HEADS):
        x, y = _fit_rows(arrays, head, splits[head] == 0, cfg["heads"])
        if len(y) == 0:
            raise UserError(f"{work}/dataset.npz: no training images for the {TITLES[head]}")
        n = len(meta["names"][head])
        evaluation[head], logs[head] = heads.fit(heads.init(jax.random.fold_in(key, 2 * k), x, n), jax.random.fold_in(key, 2 * k + 1),
                                                 (x, y), _subset(arrays, splits, head, 1), cfg["heads"])
        xa, ya = _fit_rows(arrays, head, _labelled_mask(arrays, head, cfg["heads"]["protocols"][head]), cfg["heads"])
        deployed[head], _ = heads.fit(heads.init(jax.random.fold_in(key, 2 * k), xa, n), jax.random.fold_in(key, 2 * k + 1),
                                      (xa, ya), (xa[:0], ya[:0]), cfg["heads"])
    sizes = {h: {name: int((splits[h] == v).sum()) for v, name in ((0, "train"), (1, "val"), (2, "test"), (-1, "unused"))}
             for h in HEADS}
    _save_heads(os.path.join(work, "heads_eval.npz"), evaluation, dict(meta, logs=logs, split_sizes=sizes))
    _save_heads(os.path.join(work, "heads.npz"), deployed, dict(meta, trained_on="all images of each head"))
    return logs


def train_images(cfg: dict, root: str, work: str, params=None) -> dict:
    """Heads from a folder-per-class image set (images.image_folder), resized to cfg["camera"]'s
    size: per head a seeded stratified split of the images (train / val / test by cfg["split"]
    fractions; there are no poses, so no gap: hold whole places out yourself by keeping them out
    of the folder), work/heads_eval.npz fitted on train (selected on val), work/heads.npz on all
    images. Returns {head: {"classes", "images", "test", "accuracy", "balanced_accuracy"}}."""
    from rsmp_jax.nav import images

    params = params or feature_params(cfg)
    cam = cfg["camera"]
    sets = images.image_folder(root, (cam["width"], cam["height"]))
    key = jax.random.PRNGKey(cfg["seed"])
    meta = {"network": efficientnet.fingerprint(efficientnet.network_of(params), cfg["features"]), "weights": efficientnet.weights_digest(params),
            "camera": cam, "names": {}, "images": root}
    evaluation, deployed, rows = {}, {}, {}
    rng = np.random.default_rng(cfg["split"]["seed"])
    for k, (head, (imgs, y, names, _)) in enumerate(sets.items()):
        x = col.extract_features(params, lambda batch: batch, imgs, cfg["collect"]["batch"], cfg["features"], desc=f"features {head}")
        u = rng.random(len(y))  # stratified: the rank of each image within its class
        frac = np.empty(len(y))
        for c in np.unique(y):
            members = np.flatnonzero(y == c)
            frac[members[np.argsort(u[members])]] = (np.arange(len(members)) + 0.5) / len(members)
        split = np.where(frac < cfg["split"]["train"], 0, np.where(frac < cfg["split"]["train"] + cfg["split"]["val"], 1, 2))
        meta["names"][head] = names
        init = lambda xs: heads.init(jax.random.fold_in(key, 2 * k), xs, len(names))
        evaluation[head], _ = heads.fit(init(x[split == 0]), jax.random.fold_in(key, 2 * k + 1), (x[split == 0], y[split == 0]),
                                        (x[split == 1], y[split == 1]), cfg["heads"])
        deployed[head], _ = heads.fit(init(x), jax.random.fold_in(key, 2 * k + 1), (x, y), (x[:0], y[:0]), cfg["heads"])
        m = heads.metrics(y[split == 2], heads.labels(evaluation[head], x[split == 2], cfg["heads"]["relu_logits"]),
                          y[split == 0], len(names))
        rows[head] = {"classes": len(names), "images": len(y), "test": m["test"], "accuracy": m["accuracy"],
                      "balanced_accuracy": m["balanced_accuracy"]}
    os.makedirs(work, exist_ok=True)
    _save_heads(os.path.join(work, "heads_eval.npz"), evaluation, dict(meta, test=rows))
    _save_heads(os.path.join(work, "heads.npz"), deployed, dict(meta, trained_on="all images of each head"))
    return rows


def write_topology(cfg: dict, path: str) -> str:
    """The config building's topology as a user-editable JSON file (topology.building_spec) -> path."""
    write_text(path, topology.topology_json(topology.building_spec(bld.make_building(cfg["building"]))))
    return path


def predict(cfg: dict, work: str, path: str, params=None, top: int = 3) -> list:
    """Each head's `top` classes and probabilities for an image, a folder of images or an .mcap
    recording (images.read_inputs), with work/heads.npz -> [(input name, {head: [(class, p), ...]})]."""
    from rsmp_jax.nav import images

    params = params or feature_params(cfg)
    tree, meta = load_heads(work, params, cfg["features"], required=())
    cam = meta.get("camera", cfg["camera"])
    names, imgs = images.read_inputs(path, (cam["width"], cam["height"]))
    x = col.extract_features(params, lambda batch: batch, imgs, cfg["collect"]["batch"], cfg["features"])
    probs = {h: np.asarray(heads.predict(p, x, cfg["heads"]["relu_logits"])) for h, p in tree.items()}
    out = []
    for i, name in enumerate(names):
        best = {h: [(meta["names"][h][c], float(p[i, c])) for c in np.argsort(-p[i])[:top]] for h, p in probs.items()}
        out.append((name, best))
    return out


def load_heads(work: str, params, pooling: str, name: str = "heads.npz", required=HEADS) -> tuple:
    """-> (heads tree, meta) of work/name, refused when corrupt, made on other features, or missing one
    of the `required` heads (the closed loop needs all three; `rsmp nav predict` takes any)."""
    path = os.path.join(work, name)
    if not os.path.isfile(path):
        raise UserError(f"{path}: trained heads not found (run `rsmp nav train` first)")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            tree = {}
            for name in z.files:
                if name == "meta":
                    continue
                head, group, leaf = name.split("/")
                tree.setdefault(head, {}).setdefault(group, {})[leaf] = jax.numpy.asarray(z[name])
    except Exception as err:  # zipfile, numpy and json raise many types for bad bytes
        raise UserError(f"{path}: corrupt heads file ({type(err).__name__}); re-run `rsmp nav train`") from None
    if not tree or set(tree) - set(HEADS) or set(required) - set(tree):
        expected = sorted(required) if required else f"some of {sorted(HEADS)}"
        raise UserError(f"{path}: holds the heads {sorted(tree)}, expected {expected}; re-run `rsmp nav train`")
    want = efficientnet.fingerprint(efficientnet.network_of(params), pooling)
    if meta.get("weights") != efficientnet.weights_digest(params) or meta.get("network") != want:
        raise UserError(f"{path}: heads were trained on features {meta.get('network')}, not {want} (the config's "
                        "`network`, `features` and weights); re-run `rsmp nav train` or use their config")
    return tree, meta


def table3_rows(arrays, splits, head_params, relu_logits, names, protocols) -> dict:
    """Per head: images (of its protocols), split sizes and heads.metrics on the test split."""
    rows = {}
    for head in HEADS:
        x, y = _subset(arrays, splits, head, 2)
        m = heads.metrics(y, heads.labels(head_params[head], x, relu_logits), _subset(arrays, splits, head, 0)[1], len(names[head]))
        rows[head] = dict(m, images=len(_labelled(arrays, head, protocols[head])[1]), train=int((splits[head] == 0).sum()),
                          val=int((splits[head] == 1).sum()))
    return rows


def srm_arbitrary_poses(b, arrays, splits, srm_params, relu_logits, split_cfg, protocols) -> dict:
    """The SRM (trained on its own stations) on the other collections' poses that no SRM training
    pose lies near (0.5 m and 15 degrees): accuracy near a bin edge (the state changes within 5 cm
    or 3 degrees) and away from it."""
    poses = arrays["poses"]
    idx = np.flatnonzero((arrays["srm"] >= 0) & ~np.isin(arrays["protocol"], protocols))
    idx = idx[~col.near_any(poses[idx], poses[splits["srm"] == 0], split_cfg["gap_m"], split_cfg["gap_deg"])]
    edge = regions.near_bin_edge(b, poses[idx])
    right = heads.labels(srm_params, arrays["features"][idx], relu_logits) == arrays["srm"][idx]
    return {name: {"images": int(m.sum()), "accuracy": float(right[m].mean()) if m.any() else float("nan")}
            for name, m in (("near_edge", edge), ("away_from_edge", ~edge), ("all", np.ones_like(edge)))}


def loop_setup(cfg, work, params):
    """-> (models, heads meta, closed-loop cfg) for driving with work/heads.npz."""
    head_params, meta = load_heads(work, params, cfg["features"])
    models = {"features": params, "heads": head_params}
    loop_cfg = dict(control=cfg["control"], robot=cfg["robot"], relu_logits=cfg["heads"]["relu_logits"],
                    max_steps=cfg["collect"]["max_steps"], batch=cfg["collect"]["batch"], pooling=cfg["features"])
    return models, meta, loop_cfg


def pooled_view(feats: np.ndarray, source: str, pooling: str, size: tuple = (128, 128),
                network: str = efficientnet.DEFAULT_NETWORK) -> np.ndarray:
    """Features of pooling `source` ("layout" or "layout4", efficientnet.features) -> the same
    images' features of a pooling they contain: "layout" (the first 5632 of Lite0's layout4 at 128 x 128),
    "halves" (the first 2560) or "mean" (the two halves' average: the global mean when the final
    map's width is even, as at 128 x 128, where it is 4 x 4). size: the images' (width, height)."""
    d = efficientnet.FEATURE_DIM
    if pooling == source:
        return feats
    if pooling == "layout":
        w8, h8, w16, h16 = (-(-size[0] // 8), -(-size[1] // 8), -(-size[0] // 16), -(-size[1] // 16))
        c = efficientnet.strip_channels(network)
        return feats[:, :2 * d + (w16 + h16) * c[16] + (w8 + h8) * c[8]]
    halves = feats[:, :2 * d]
    return halves if pooling == "halves" else (halves[:, :d] + halves[:, d:]) / 2


def validate_heads(cfg: dict, work: str, params=None) -> list:
    """Head settings compared on each head's validation split only (the test split is never
    read): per override of cfg["heads"] / cfg["features"] (a pooling the cache's contains) in cfg["validation"]["heads"], the
    validation accuracy and balanced accuracy of heads fitted on the train split; only the heads
    cfg["validation"]["compare"] names (default all three)."""
    params = params or feature_params(cfg)
    source = cfg.get("cache_features", cfg["features"])
    arrays, meta = col.load_dataset(os.path.join(work, "dataset.npz"), params, source)
    if source not in ("layout", "layout4"):
        raise UserError(f"{work}/dataset.npz: the pooling comparison needs a `layout` or `layout4` feature cache "
                        f"(this one: {source})")
    splits = splits_of(arrays, cfg)
    key = jax.random.PRNGKey(cfg["seed"])
    rows = []
    for over in cfg["validation"]["heads"]:
        hcfg = dict(cfg["heads"], **{k: v for k, v in over.items() if k != "features"})
        view = _pooled_arrays(arrays, source, over.get("features", cfg["features"]), cfg)
        row = {}
        for k, head in enumerate(HEADS):
            if head not in cfg["validation"].get("compare", HEADS):
                continue
            x, y = _fit_rows(view, head, splits[head] == 0, hcfg)
            xv, yv = _subset(view, splits, head, 1)
            p, _ = heads.fit(heads.init(jax.random.fold_in(key, 2 * k), x, len(meta["names"][head])),
                             jax.random.fold_in(key, 2 * k + 1), (x, y), (xv, yv), hcfg)
            m = heads.metrics(yv, heads.labels(p, xv, hcfg["relu_logits"]), y, len(meta["names"][head]))
            row[head] = {"val": m["test"], "train": int(len(y)), "accuracy": m["accuracy"], "balanced_accuracy": m["balanced_accuracy"]}
        rows.append((over, row))
    return rows


def validate(cfg: dict, work: str, out: str, params=None) -> list:
    """Choose controller settings on validation runs, never on the test runs: the Table 4 protocol
    towards other rooms (cfg["validation"]["rooms"]) with other seeds, once per candidate override
    of cfg["control"] in cfg["validation"]["control"]; writes out/validation.md, returns the rows."""
    params = params or feature_params(cfg)
    models, meta, loop_cfg = loop_setup(cfg, work, params)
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


def validate_all(cfg: dict, work: str, out: str, params=None, control: bool = True) -> tuple:
    """`rsmp nav validate`: head settings on the validation split (out/validation_heads.md), then
    (with `control`) controller settings on validation runs (out/validation.md)."""
    params = params or feature_params(cfg)
    head_rows = validate_heads(cfg, work, params)
    os.makedirs(out, exist_ok=True)
    write_text(os.path.join(out, "validation_heads.md"), reports.validation_heads_markdown(cfg, head_rows))
    return head_rows, validate(cfg, work, out, params) if control else []


def run(cfg: dict, work: str, out: str, params=None, closed: bool = True) -> dict:
    """Closed-loop experiments and all reports; returns the summary dict (also out/results.json).
    closed=False: Table 3 only (out/table3.md, the confusion PNGs, out/results.json)."""
    params = params or feature_params(cfg)
    models, meta, loop_cfg = loop_setup(cfg, work, params)
    head_params, relu = models["heads"], cfg["heads"]["relu_logits"]
    arrays, _ = base_dataset(cfg, work, params)
    os.makedirs(out, exist_ok=True)
    seeds = cfg["collect"]["seeds"]
    summary = {"config": cfg["name"], "table3": {}, "table4": {}, "figure10": {}, "variants": []}

    env = environment(cfg["building"], cfg)
    splits = splits_of(arrays, cfg)
    eval_params, _ = load_heads(work, params, cfg["features"], "heads_eval.npz")
    summary["table3"] = table3_rows(arrays, splits, eval_params, relu, meta["names"], cfg["heads"]["protocols"])
    summary["srm_arbitrary"] = srm_arbitrary_poses(env["building"], arrays, splits, eval_params["srm"], relu, cfg["split"],
                                                   cfg["heads"]["protocols"]["srm"])
    for head in HEADS:
        reports.plot_confusion(summary["table3"][head]["confusion"], meta["names"][head], os.path.join(out, f"confusion_{head}.png"),
                               f"{TITLES[head]} on the test split (config {cfg['name']}), rows: truth, row-normalised")
    if not closed:
        reports.write_table3(cfg, out, summary)
        write_text(os.path.join(out, "results.json"), json.dumps(summary, indent=1, default=float))
        return summary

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
        acc = {h: heads.metrics(y, heads.labels(head_params[h], x, relu), y, len(meta["names"][h]))
               for h in HEADS for x, y in [_labelled(varrays, h)]}
        row = {"variant": k, "accuracy": {h: v["accuracy"] for h, v in acc.items()},
               "balanced_accuracy": {h: v["balanced_accuracy"] for h, v in acc.items()}, "test_images": {h: v["test"] for h, v in acc.items()}}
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


