"""`rsmp train` (see docs/training.md): parse the arguments, call rsmp_jax.train.loop.train."""


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a map predictor (resumes if the run dir has a checkpoint)")
    p.add_argument("--config", required=True, help="experiments/FILE.py:VARIANT, e.g. experiments/cpu.py:m5")
    p.add_argument("--run-dir", required=True, help="run directory (config, log, checkpoint)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--max-seconds", type=float, default=None,
                   help="stop after this much wall time (and on SIGINT/SIGTERM), saving a checkpoint first; the "
                        "same command resumes")
    p.add_argument("--coordinator", default=None,
                   help="multi-host: HOST:PORT of process 0, for jax.distributed.initialize (docs/training.md)")
    p.add_argument("--num-processes", type=int, default=None, help="multi-host: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-host: this process's index")
    p.set_defaults(run=run_train)


def run_train(args):
    from rsmp_jax.errors import SIGNAL_EXIT_CODES, UserError
    from rsmp_jax.files import check_writable
    from rsmp_jax.train.config import load_config
    from rsmp_jax.train.loop import train

    check_multi_host(args.coordinator, args.num_processes, args.process_id)
    if args.max_seconds is not None and args.max_seconds < 0:
        raise UserError(f"--max-seconds must be >= 0, got {args.max_seconds}")
    check_writable(args.run_dir, "--run-dir", folder=True)
    if args.coordinator:
        import jax

        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    summary = train(load_config(args.config), args.run_dir, progress=not args.no_progress, max_seconds=args.max_seconds)
    if "loss" in summary:
        speed = f", {summary['maps_per_s']:.1f} maps/s" if "maps_per_s" in summary else ""
        print(f"{args.run_dir}: step {summary['step']} of {summary['total_steps']}, loss {summary['loss']:.4f}{speed}")
    if summary.get("stopped"):
        print(f"{args.run_dir}: stopped ({summary['stopped']}) at step {summary['step']} of {summary['total_steps']}, "
              "checkpoint saved; the same command resumes")
        return SIGNAL_EXIT_CODES.get(summary["stopped"], 0)  # a time cap exits 0


def check_multi_host(coordinator, num_processes, process_id) -> None:
    """The three multi-host options go together (all or none), with 0 <= process id < processes."""
    from rsmp_jax.errors import UserError

    given = {"--coordinator": coordinator, "--num-processes": num_processes, "--process-id": process_id}
    if all(v is None for v in given.values()):
        return
    missing = [name for name, value in given.items() if value is None]
    if missing:
        raise UserError(f"multi-host training needs --coordinator, --num-processes and --process-id together "
                        f"(docs/training.md); missing {', '.join(missing)}")
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise UserError(f"--num-processes must be >= 1 and --process-id in 0..{num_processes - 1}, got "
                        f"--num-processes {num_processes} --process-id {process_id}")
