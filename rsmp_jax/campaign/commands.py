"""`rsmp tables`, `rsmp summary`, `rsmp ablation` and `rsmp figures` (see docs/training.md): parse the
arguments, call rsmp_jax.campaign and rsmp_jax.eval.tables / summary."""


OUT_HELP = "where the tables and figures go (default: experiments/results for cpu, experiments/results/PROTOCOL else)"


def register(subparsers) -> None:
    p = subparsers.add_parser("tables", help="write the paper's Tables 1-3 from run directories")
    p.add_argument("--runs", default="experiments/results/runs", help="folder of run directories or their records")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--tables", default="experiments/map_prediction.py", help="file defining TABLES")
    p.add_argument("--out", help=OUT_HELP)
    p.set_defaults(run=run_tables)

    p = subparsers.add_parser("summary", help="every row of Tables 1-3 for several protocols in one table "
                                              "(experiments/results/summary.md and the README's copy)")
    p.add_argument("--runs", default="experiments/results/runs", help="folder of run directories or their records")
    p.add_argument("--protocols", default="cpu,cpu_wide", help="comma-separated protocols, one column each")
    p.add_argument("--tables", default="experiments/map_prediction.py", help="file defining TABLES")
    p.add_argument("--out", default="experiments/results/summary.md")
    p.add_argument("--readme", help="also rewrite this file's results summary block (make tables: README.md)")
    p.set_defaults(run=run_summary)

    p = subparsers.add_parser("budget", help="M5 - M0 at 1x, 2x and 4x the cpu protocol's steps (issue 31): the "
                                             "table and val curves from the run records")
    p.add_argument("--runs", default="experiments/results/runs", help="folder of run directories or their records")
    p.add_argument("--out", default="experiments/results/relation/budget.md")
    p.set_defaults(run=run_budget)

    p = subparsers.add_parser("ablation", help="train and evaluate every variant of the tables, then write them")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--runs", default="runs")
    p.add_argument("--experiments", default="experiments", help="folder with map_prediction.py and PROTOCOL.py")
    p.add_argument("--out", help=OUT_HELP)
    p.add_argument("--records", default="experiments/results/runs",
                   help="where each finished run's record (config, log, metrics) is copied; the tables read it")
    p.add_argument("--seeds", default="0", help="comma-separated train seeds, e.g. 0,1,2")
    p.add_argument("--variants", default="", help="comma-separated variants (default: every variant of the tables)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--status", action="store_true",
                   help="train nothing: print where each of these runs stands (done, running, stopped, not started) "
                        "and the training time left")
    p.set_defaults(run=run_ablation)

    p = subparsers.add_parser("figures", help="the paper's Figs. 8-9 from trained runs: methods side by side, "
                                              "one test episode step by step")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--runs", default="runs", help="folder of the run directories (with checkpoints)")
    p.add_argument("--seed", type=int, default=0, help="which seed's runs to show")
    p.add_argument("--only", choices=("8", "9"), help="make only this figure (default: both)")
    p.add_argument("--out", help=OUT_HELP)
    p.set_defaults(run=run_figures)


def _out_dir(args) -> str:
    """--out, or the protocol's default results folder."""
    from rsmp_jax.eval.tables import results_dir

    return args.out or results_dir(args.protocol)


def run_tables(args) -> None:
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.tables import write_tables
    from rsmp_jax.files import check_writable

    check_writable(_out_dir(args), "--out", folder=True)
    for path in write_tables(load_attribute(args.tables, "TABLES"), args.runs, args.protocol, _out_dir(args)):
        print(f"wrote {path}")


def run_summary(args) -> None:
    from pathlib import Path

    from rsmp_jax.configs import load_attribute
    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.summary import replace_block, summary_markdown
    from rsmp_jax.files import check_writable, write_text

    check_writable(args.out, "--out", folder=False, inputs=[args.readme, args.tables])
    tables = load_attribute(args.tables, "TABLES")
    protocols = tuple(p.strip() for p in args.protocols.split(",") if p.strip())
    readme = None
    if args.readme:  # checked first, so that a bad --readme writes nothing
        path = Path(args.readme)
        if not path.is_file():
            raise UserError(f"--readme {path}: no such file")
        readme = (path, replace_block(path.read_text(), summary_markdown(tables, args.runs, protocols, path.parent)))
    out = Path(args.out)
    write_text(out, "# Map prediction: results summary\n\n" + summary_markdown(tables, args.runs, protocols, out.parent))
    print(f"wrote {out}")
    if readme:
        write_text(*readme)
        print(f"wrote {readme[0]} (its results summary block)")


def run_ablation(args) -> None:
    from rsmp_jax.campaign.ablation import run_ablation as run
    from rsmp_jax.errors import UserError

    try:
        seeds = tuple(int(s) for s in args.seeds.split(",") if s.strip())
    except ValueError:
        raise UserError(f"--seeds: expected comma-separated integers, got {args.seeds!r}") from None
    variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
    if args.status:
        from rsmp_jax.campaign.status import campaign_status, status_table

        print(status_table(campaign_status(args.protocol, args.runs, experiments=args.experiments, records=args.records,
                                           seeds=seeds, variants=variants)), end="")
        return
    from rsmp_jax.files import check_writable

    for option, folder in (("--runs", args.runs), ("--out", _out_dir(args)), ("--records", args.records)):
        check_writable(folder, option, folder=True)
    for path in run(args.protocol, args.runs, experiments=args.experiments, out_dir=_out_dir(args), records=args.records,
                    seeds=seeds, variants=variants, progress=not args.no_progress):
        print(f"wrote {path}")


def run_figures(args) -> None:
    from pathlib import Path

    from rsmp_jax.campaign.figures import comparison_figure, episode_figure
    from rsmp_jax.eval.figures import PANELS
    from rsmp_jax.files import check_writable

    out = Path(_out_dir(args))
    check_writable(out, "--out", folder=True)
    (figure8, _), (figure9, _) = PANELS
    makers = {"8": lambda: comparison_figure(args.runs, args.protocol, out / figure8, seed=args.seed),
              "9": lambda: episode_figure(args.runs, args.protocol, out / figure9, seed=args.seed)}
    for number, make in makers.items():
        if args.only in (None, number):
            print(f"wrote {make()}")
    print("the tables link them: run `rsmp tables` (make tables) to add the links")


def run_budget(args) -> None:
    from pathlib import Path

    from rsmp_jax.eval.budget import budget_table
    from rsmp_jax.files import check_writable, write_text

    out = Path(args.out)
    check_writable(out, "--out", folder=False)
    text, _ = budget_table(args.runs, out.parent)
    write_text(out, "# Does the budget change the sign of M5 - M0? (issue 31)\n\nWritten by `make tables` (`rsmp "
               f"budget --runs {args.runs}`) from the run records of the protocols cpu, cpu_2x and cpu_4x "
               "(`make ablation PROTOCOL=cpu_2x SEEDS=0,1,2 VARIANTS=m0,m5`, the same with cpu_4x).\n\n" + text)
    print(f"wrote {out}")
