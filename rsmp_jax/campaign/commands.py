"""`rsmp tables` and `rsmp ablation` (see docs/training.md): parse the arguments, call rsmp_jax.campaign
and rsmp_jax.eval.tables."""


def register(subparsers) -> None:
    p = subparsers.add_parser("tables", help="write the paper's Tables 1-3 from run directories")
    p.add_argument("--runs", default="runs", help="folder of run directories")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--tables", default="experiments/map_prediction.py", help="file defining TABLES")
    p.add_argument("--out", default="experiments/results")
    p.set_defaults(run=run_tables)

    p = subparsers.add_parser("ablation", help="train and evaluate every variant of the tables, then write them")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--runs", default="runs")
    p.add_argument("--experiments", default="experiments", help="folder with map_prediction.py and PROTOCOL.py")
    p.add_argument("--out", default="experiments/results")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(run=run_ablation)


def run_tables(args) -> None:
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.tables import write_tables

    for path in write_tables(load_attribute(args.tables, "TABLES"), args.runs, args.protocol, args.out):
        print(f"wrote {path}")


def run_ablation(args) -> None:
    from rsmp_jax.campaign.ablation import run_ablation as run

    for path in run(args.protocol, args.runs, experiments=args.experiments, out_dir=args.out,
                    progress=not args.no_progress):
        print(f"wrote {path}")
