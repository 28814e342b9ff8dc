"""`rsmp eval`, `rsmp predict` and `rsmp ship` (see docs/training.md): parse the arguments, call rsmp_jax.eval."""

import sys

from rsmp_jax.data.recording_options import add_recording_arguments


def register(subparsers) -> None:
    p = subparsers.add_parser("eval", help="score a run on a split: metrics JSON + per-class Markdown table")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--batch-size", type=int, default=None, help="default: the config's train.eval_batch_size")
    p.set_defaults(run=run_eval)

    p = subparsers.add_parser("predict", help="predicted maps for maps in an .npz or an MCAP recording: an MCAP of "
                                              "world-frame OccupancyGrid + foxglove.Grid, or PNG panels; and an npz "
                                              "of class probabilities")
    p.add_argument("--run-dir", default=None, help="a run directory (its checkpoint) or a shipped-model folder; "
                                                  "default: the model shipped in the package (`rsmp ship`)")
    p.add_argument("--beside", action="append", default=[], metavar="RUN_DIR",
                   help="another model's predictions as one more PNG column (repeatable): a run directory, a "
                        "shipped-model folder, or 'shipped' for the shipped model")
    p.add_argument("input", help='.npz with "map" (N, H, W, 27), optional "labels", "observed" (e.g. a dataset shard, '
                                 'or the maps.npz of `rsmp accumulate`), or an .mcap recording (accumulated as '
                                 '`rsmp accumulate` does, with the same options)')
    p.add_argument("--out", default=None, help="PRED.mcap: per map, the input and the prediction as nav_msgs/"
                                               "OccupancyGrid and foxglove.Grid in the world frame (needs a recording "
                                               "or accumulate's maps.npz); or PRED.png: panels of at most 16 maps "
                                               "(default RUN_DIR/predictions/<input name>.png, for the shipped model "
                                               "predictions/<input name>.png). The probabilities (of the --run-dir "
                                               "model) and the maps' poses go to the same name with .npz")
    p.add_argument("--start", type=int, default=0, help="first map (default 0)")
    p.add_argument("--count", type=int, default=None, help="number of maps (default: every map from --start to "
                                                           "the last; a recording's last frames are its most observed)")
    add_recording_arguments(p)
    p.set_defaults(run=run_predict)

    p = subparsers.add_parser("ship", help="install a finished, test-evaluated run's model as the package's shipped "
                                           "model (rsmp_jax/pretrained/), which `rsmp predict` uses by default")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--out", default=None, help="default: rsmp_jax/pretrained/ of the package")
    p.set_defaults(run=run_ship)

    p = subparsers.add_parser("knockout", help="score a trained model with each relationship module (SeGRM, SpGRM) "
                                               "switched off, everywhere and block by block (nothing retrained)")
    p.add_argument("--run-dir", default=None, help="a run directory or a shipped-model folder; default: the shipped model")
    p.add_argument("--split", default="val")
    p.add_argument("--out", default=None, help="Markdown path (the JSON beside it); default: print only")
    p.set_defaults(run=run_knockout)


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
    beside = [None if source == "shipped" else source for source in args.beside]
    out, npz = predict_file(args.run_dir, args.input, out=args.out, start=args.start, count=args.count,
                            recording=recording, beside=beside)
    print(f"wrote {out} and {npz} (class probabilities, poses)")


def run_ship(args) -> None:
    from rsmp_jax.eval.shipped import MODEL, ship_run

    out = ship_run(args.run_dir, args.out)
    print(f"installed {args.run_dir} as the shipped model: {out} ({(out / MODEL).stat().st_size / 1e6:.1f} MB "
          f"model.npz, config.json, metrics-test.json, README.md); commit it with `git add {out}`")


def run_knockout(args) -> None:
    from pathlib import Path

    from rsmp_jax.eval.knockout import knockout, knockout_table
    from rsmp_jax.files import check_writable, write_json, write_text

    if args.out is not None:
        check_writable(args.out, "--out", folder=False)
    result = knockout(args.run_dir, args.split)
    text = knockout_table(result, f"Relationship modules switched off: {result['config']} on {args.split}")
    sys.stdout.write(text)
    if args.out is not None:
        write_text(args.out, text)
        write_json(Path(args.out).with_suffix(".json"), result)
        print(f"wrote {args.out} and its .json")
