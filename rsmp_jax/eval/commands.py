"""`rsmp eval` and `rsmp predict` (see docs/training.md): parse the arguments, call rsmp_jax.eval."""

import sys

from rsmp_jax.data.recording_options import add_recording_arguments


def register(subparsers) -> None:
    p = subparsers.add_parser("eval", help="score a run on a split: metrics JSON + per-class Markdown table")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--batch-size", type=int, default=None, help="default: the config's train.eval_batch_size")
    p.set_defaults(run=run_eval)

    p = subparsers.add_parser("predict", help="predicted maps (npz of class probabilities + PNG panels) for maps in an "
                                              ".npz or an MCAP recording")
    p.add_argument("--run-dir", required=True)
    p.add_argument("input", help='.npz with "map" (N, H, W, 27), optional "labels", "observed" (e.g. a dataset shard), '
                                 'or an .mcap recording (accumulated as `rsmp accumulate` does, with the same options)')
    p.add_argument("--out", default=None, help="PNG path (default RUN_DIR/predictions/<input name>.png); the "
                                               "probabilities go to the same name with .npz")
    p.add_argument("--start", type=int, default=0, help="first map")
    p.add_argument("--count", type=int, default=4, help="number of maps (rows)")
    add_recording_arguments(p)
    p.set_defaults(run=run_predict)


def run_eval(args) -> None:
    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.report import per_class_table
    from rsmp_jax.eval.run import evaluate_run, metrics_path
    from rsmp_jax.files import check_writable

    if args.batch_size is not None and args.batch_size < 1:
        raise UserError(f"--batch-size must be >= 1, got {args.batch_size}")
    check_writable(metrics_path(args.run_dir, args.split), "--run-dir", folder=False)
    check_writable(metrics_path(args.run_dir, args.split).with_suffix(".md"), "--run-dir", folder=False)
    result = evaluate_run(args.run_dir, args.split, batch_size=args.batch_size)
    sys.stdout.write(per_class_table(result, f"{result['config']} on {args.split}"))
    print(f"\nwrote {metrics_path(args.run_dir, args.split)} and its .md")


def run_predict(args) -> None:
    from rsmp_jax.data.recording_options import recording_options
    from rsmp_jax.eval.predict import predict_file

    recording = recording_options(args) if args.input.endswith(".mcap") else None
    png, npz = predict_file(args.run_dir, args.input, out=args.out, start=args.start, count=args.count,
                            recording=recording)
    print(f"wrote {png} and {npz} (class probabilities)")
