"""`rsmp objectnav episodes|run|resume|report`: object-goal navigation with predicted maps (docs/objectnav.md).

    rsmp objectnav episodes --config experiments/objectnav.py:val          # the split's committed episode list
    rsmp objectnav run --config experiments/objectnav.py:small --out data/objectnav/small [--row NAME=SPEC ...]
    rsmp objectnav resume --out data/objectnav/small                        # continue a killed run
    rsmp objectnav report --out data/objectnav/small [--results DIR] [--with FOLDER]   # tables and figures
"""

DEFAULT_CONFIG = "experiments/objectnav.py:small"


def register(subparsers) -> None:
    parser = subparsers.add_parser("objectnav", help="object-goal navigation with predicted maps",
                                   description=__doc__.split("\n\n")[0])
    stages = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    episodes = stages.add_parser("episodes", help="sample and write a split's episode list (val or test houses)")
    episodes.add_argument("--config", default=DEFAULT_CONFIG)
    episodes.add_argument("--out", help="file to write (default: the config's episode list of its split)")
    run = stages.add_parser("run", help="run the config's rows on its episodes (resumes a folder of the same settings)")
    run.add_argument("--config", default=DEFAULT_CONFIG)
    run.add_argument("--out", required=True, help="output folder (records, run.json)")
    run.add_argument("--row", action="append", default=[], metavar="NAME=SPEC",
                     help="add or replace a row: partial, oracle, shipped, run:DIR, ensemble:DIR,DIR,...")
    run.add_argument("--only", help="comma-separated row names to keep (after --row)")
    run.add_argument("--episodes", type=int, help="the first N episodes of the split (overrides the config)")
    resume = stages.add_parser("resume", help="continue a run from its folder's own settings")
    resume.add_argument("--out", required=True)
    report = stages.add_parser("report", help="tables (results.md, results.json) and figures of a folder")
    report.add_argument("--out", required=True)
    report.add_argument("--results", help="where to write them (default OUT/report)")
    report.add_argument("--episode", help="the episode id drawn in trajectories.png (default: the first)")
    report.add_argument("--with", dest="others", action="append", default=[], metavar="FOLDER",
                        help="add the rows of another folder of the same episodes, rules and mapping (another "
                             "agent setting); repeatable")
    for p in (run, resume):
        p.add_argument("--no-progress", dest="progress", action="store_false")
    parser.set_defaults(run=_run)


def _config(args) -> dict:
    from rsmp_jax.configs import load_config
    from rsmp_jax.errors import UserError

    config = load_config(args.config, default_arg="small")
    for spec in getattr(args, "row", []):
        name, sep, value = spec.partition("=")
        if not sep or not name or not value:
            raise UserError(f"--row {spec!r}: expected NAME=SPEC (e.g. m0=run:runs/cpu-m0-s0)")
        config["rows"] = {**config["rows"], name: value}
    if getattr(args, "only", None):
        keep = args.only.split(",")
        unknown = [k for k in keep if k not in config["rows"]]
        if unknown:
            raise UserError(f"--only: no row {', '.join(unknown)} (rows: {', '.join(config['rows'])})")
        config["rows"] = {k: config["rows"][k] for k in keep}
    if getattr(args, "episodes", None) is not None:
        if args.episodes < 1:
            raise UserError(f"--episodes must be >= 1, got {args.episodes}")
        config["episodes"] = args.episodes
    return config


def _run(args) -> int:
    from rsmp_jax.objectnav import runner

    if args.stage == "episodes":
        from rsmp_jax.objectnav.episodes import write_episodes, sample_episodes
        from tqdm import tqdm

        config = _config(args)
        split, lists = config["split"], config["episode_lists"]
        out = args.out or runner.episode_list_path(config, split)
        episodes = sample_episodes(split, lists[split]["houses"], lists[split]["per_house"], lists["seed"],
                                   config["rules"], progress=lambda seeds: tqdm(seeds, desc=f"{split} houses"))
        write_episodes(out, episodes, {"split": split, "seed": lists["seed"], **lists[split], "rules": config["rules"],
                                       "command": f"rsmp objectnav episodes --config {args.config}"})
        print(f"{len(episodes)} {split} episodes -> {out}")
    elif args.stage == "run":
        print(f"{runner.run_folder(_config(args), args.out, args.progress)} episodes run -> {args.out}")
    elif args.stage == "resume":
        print(f"{runner.resume_folder(args.out, args.progress)} episodes run -> {args.out}")
    else:
        from rsmp_jax.objectnav.report import write_report

        print(f"report -> {write_report(args.out, args.results, args.episode, args.others)}")
    return 0
