"""`rsmp nav collect|train|run|all`: the visual semantic navigation experiments (docs/navigation.md).

    rsmp nav all --config experiments/nav.py:small --work data/nav/small --out experiments/results/nav

collect renders the paper's three image collections and caches frozen EfficientNet-Lite0 features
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
    from rsmp_jax.nav import efficientnet, experiment

    cfg = _config(args.config)
    if args.weights:
        cfg["weights"] = args.weights
    params = efficientnet.load_params(cfg["weights"])
    stages = ("collect", "train", "run") if args.stage == "all" else (args.stage,)
    for stage in stages:
        t0 = time.time()
        if stage == "collect":
            counts = experiment.collect(cfg, args.work, params)
            print(f"collect: {counts} images -> {args.work} ({time.time() - t0:.0f} s)")
        elif stage == "train":
            logs = experiment.train(cfg, args.work, params)
            finals = {h: round(log[-1]["val_acc"], 3) for h, log in logs.items()}
            print(f"train: validation accuracy {finals} -> {args.work}/heads.npz ({time.time() - t0:.0f} s)")
        elif stage == "validate":
            rows = experiment.validate(cfg, args.work, args.out, params)
            print(f"validate: {[(over, sm['success'], sm['episodes']) for over, sm in rows]} -> {args.out}/validation.md "
                  f"({time.time() - t0:.0f} s)")
        else:
            s = experiment.run(cfg, args.work, args.out, params)
            t3 = {h: round(100 * v["accuracy"], 1) for h, v in s["table3"].items()}
            print(f"run: test accuracy % {t3}; Table 4 success {s['table4']['success']}/{s['table4']['episodes']}, "
                  f"Figure 10 success {s['figure10']['success']}/{s['figure10']['episodes']} -> {args.out} ({time.time() - t0:.0f} s)")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser("nav", help="visual semantic navigation: collect, train, run",
                                   description=__doc__.splitlines()[0])
    parser.add_argument("stage", choices=("collect", "train", "validate", "run", "all"),
                        help="all = collect, train, run; validate compares controller settings on validation runs")
    parser.add_argument("--config", default=DEFAULT_CONFIG, help="FILE.py:NAME (default %(default)s)")
    parser.add_argument("--work", default="data/nav/small", help="dataset and heads folder (default %(default)s)")
    parser.add_argument("--out", default="experiments/results/nav", help="results folder (default %(default)s)")
    parser.add_argument("--weights", default=None, help="EfficientNet-Lite0 .pth (default: the pip package's file)")
    parser.set_defaults(run=_run)
