"""`rsmp nav collect|train|validate|run|all|predict|topology|buildings|trace`: visual semantic navigation (docs/navigation.md).

    rsmp nav all --config experiments/nav.py:small --work data/nav/small --out experiments/results/nav
    rsmp nav train --images DIR --work W        # heads from a folder-per-class image set (DIR/<head>/<class>/*)
    rsmp nav predict IMG|DIR|REC.mcap --work W  # each head's top classes and probabilities
    rsmp nav topology --out FILE.json           # the config building's topology file, to edit for your building
    rsmp nav buildings --config experiments/nav.py:buildings --work data/nav/buildings --out experiments/results/nav/buildings
    rsmp nav trace --only 3 --task PLOL ...     # one task of building 3 driven alone, each step's perception logged

collect renders the paper's three image collections and caches frozen EfficientNet-Lite0 features (Lite2: config `network`)
in --work; train fits the PRM / 3RM / SRM heads there; validate compares the config's candidate
controller settings on validation runs (another room, other seeds: validation.md); run drives the closed-loop experiments and
writes tables (*.md), trajectory figures (*.png) and results.json to --out.
"""

import time

DEFAULT_CONFIG = "experiments/nav.py:small"


def _config(spec: str) -> dict:
    from rsmp_jax.configs import load_config
    from rsmp_jax.nav.config import check_config

    cfg = load_config(spec, default_arg="small")
    check_config(cfg, spec)
    return cfg


def _run(args) -> int:
    from rsmp_jax.errors import UserError
    from rsmp_jax.files import check_writable
    from rsmp_jax.nav import buildings, experiment, topology
    from rsmp_jax.nav.reports import TITLES

    if args.stage == "predict" and not args.input:
        raise UserError("rsmp nav predict: give an image, a folder of images or an .mcap recording")
    cfg = _config(args.config)
    if args.weights:
        cfg["weights"] = args.weights
    if args.topology:
        topology.load_topology(args.topology)  # checked before any work
        cfg["topology"] = args.topology
    if args.stage == "topology":
        check_writable(args.out, "--out", folder=False, inputs=[cfg.get("topology")])
        print(f"topology: {experiment.write_topology(cfg, args.out)}")
        return 0
    if args.stage in ("collect", "train", "all", "buildings"):
        check_writable(args.work, "--work", folder=True)
    if args.stage in ("validate", "run", "all", "buildings", "trace"):
        check_writable(args.out, "--out", folder=True)
    params = experiment.feature_params(cfg)
    stages = ("collect", "train", "run") if args.stage == "all" else (args.stage,)
    control = None
    if args.control is not None:
        candidates = cfg.get("buildings", {}).get("control", [])
        if not 0 <= args.control < len(candidates):
            raise UserError(f"--control {args.control}: the config has candidates 0..{len(candidates) - 1} (buildings.control)")
        control = candidates[args.control]
    for stage in stages:
        t0 = time.time()
        if stage == "predict":
            for name, best in experiment.predict(cfg, args.work, args.input, params, args.top):
                print(name + ": " + "; ".join(f"{TITLES[h]} " + ", ".join(f"{c} {p:.2f}" for c, p in top) for h, top in best.items()))
        elif stage == "train" and args.images:
            rows = experiment.train_images(cfg, args.images, args.work, params)
            for h, r in rows.items():
                print(f"train {h}: {r['classes']} classes, {r['images']} images; test ({r['test']} images, by image) accuracy "
                      f"{100 * r['accuracy']:.1f} %, balanced {100 * r['balanced_accuracy']:.1f} %")
            print(f"-> {args.work}/heads.npz, {args.work}/heads_eval.npz ({time.time() - t0:.0f} s)")
        elif stage == "buildings":
            only = [int(k) for k in args.only.split(",")] if args.only else None
            cands = [int(k) for k in args.candidates.split(",")] if args.candidates else None
            buildings.run(cfg, args.work, args.out, params, only, prepare_only=args.prepare_only, candidates=cands, control=control)
            print(f"buildings: -> {args.out}/buildings.md ({time.time() - t0:.0f} s)")
        elif stage == "trace":
            print(f"trace: -> {buildings.trace(cfg, int(args.only or 1), args.task, args.work, args.out, params, control)}")
        elif stage == "collect":
            counts = experiment.collect(cfg, args.work, params)
            print(f"collect: {counts} images -> {args.work} ({time.time() - t0:.0f} s)")
        elif stage == "train":
            logs = experiment.train(cfg, args.work, params)
            finals = {h: round(log[-1]["val_acc"], 3) for h, log in logs.items()}
            print(f"train: validation accuracy {finals} -> {args.work}/heads.npz ({time.time() - t0:.0f} s)")
        elif stage == "validate":
            head_rows, rows = experiment.validate_all(cfg, args.work, args.out, params, control=not args.heads_only)
            control, also = ("", "") if args.heads_only else (
                f"; control {[(over, sm['success'], sm['episodes']) for over, sm in rows]}", ", validation.md")
            print(f"validate: heads {[(over, {h: round(100 * v['accuracy'], 1) for h, v in r.items()}) for over, r in head_rows]}"
                  f"{control} -> {args.out}/validation_heads.md{also} ({time.time() - t0:.0f} s)")
        else:
            s = experiment.run(cfg, args.work, args.out, params, closed=not args.table3_only)
            t3 = {h: round(100 * v["accuracy"], 1) for h, v in s["table3"].items()}
            if args.table3_only:
                print(f"run: test accuracy % {t3} -> {args.out}/table3.md ({time.time() - t0:.0f} s)")
                continue
            print(f"run: test accuracy % {t3}; Table 4 success {s['table4']['success']}/{s['table4']['episodes']}, "
                  f"Figure 10 success {s['figure10']['success']}/{s['figure10']['episodes']} -> {args.out} ({time.time() - t0:.0f} s)")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser("nav", help="visual semantic navigation: collect, train, run",
                                   description=__doc__.splitlines()[0])
    parser.add_argument("stage", choices=("collect", "train", "validate", "run", "all", "predict", "topology", "buildings", "trace"),
                        help="all = collect, train, run; validate compares settings on validation data and runs; "
                             "predict: the heads on INPUT; topology: write the building's topology file to --out; "
                             "buildings: collect, train and run in each generated building (docs/navigation.md); "
                             "trace: one task of building --only driven alone, each step's perception beside the truth")
    parser.add_argument("input", nargs="?", help="predict: an image, a folder of images or an .mcap recording")
    parser.add_argument("--images", default=None, help="train: a folder-per-class image set DIR/<prm|rrm|srm>/<class>/*")
    parser.add_argument("--topology", default=None, help="a building/topology JSON file for the planner (docs/navigation.md)")
    parser.add_argument("--table3-only", action="store_true", help="run: Table 3 only (no closed-loop runs)")
    parser.add_argument("--heads-only", action="store_true", help="validate: only the head settings (no closed-loop runs)")
    parser.add_argument("--only", default=None, help="buildings: comma-separated building indices (0 = validation; default all); trace: one (default 1)")
    parser.add_argument("--prepare-only", action="store_true", help="buildings: only collect and train (no closed loop)")
    parser.add_argument("--candidates", default=None,
                        help="buildings: the validation building's control candidates (indices) this process drives; default all")
    parser.add_argument("--control", type=int, default=None,
                        help="buildings (test buildings) and trace: drive with candidate I of the config's buildings.control "
                             "instead of the validation choice (a comparison)")
    parser.add_argument("--task", default="PCOC", help="trace: a Table 4 start state or the Figure 10 tour's name; NAME#K: the K-th task so named (default %(default)s)")
    parser.add_argument("--top", type=int, default=3, help="predict: classes shown per head (default %(default)s)")
    parser.add_argument("--config", default=DEFAULT_CONFIG, help="FILE.py:NAME (default %(default)s)")
    parser.add_argument("--work", default="data/nav/small", help="dataset and heads folder (default %(default)s)")
    parser.add_argument("--out", default="experiments/results/nav", help="results folder, or the topology file (default %(default)s)")
    parser.add_argument("--weights", default=None, help="the feature network's .pth (default: its pip package's file; the config's `network`, default lite0)")
    parser.set_defaults(run=_run)
