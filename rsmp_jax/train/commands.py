"""`rsmp train`, `rsmp eval`, `rsmp predict`, `rsmp tables`, `rsmp ablation` (see docs/training.md)."""

import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a map predictor (resumes if the run dir has a checkpoint)")
    p.add_argument("--config", required=True, help="experiments/FILE.py:VARIANT, e.g. experiments/cpu.py:m5")
    p.add_argument("--run-dir", required=True, help="run directory (config, log, checkpoint)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", default=None,
                   help="multi-host: HOST:PORT of process 0, for jax.distributed.initialize (docs/training.md)")
    p.add_argument("--num-processes", type=int, default=None, help="multi-host: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-host: this process's index")
    p.set_defaults(run=run_train)

    p = subparsers.add_parser("eval", help="score a run on a split: metrics JSON + per-class Markdown table")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--batch-size", type=int, default=None, help="default: the config's train.eval_batch_size")
    p.set_defaults(run=run_eval)

    p = subparsers.add_parser("predict", help="PNG panels input / prediction / ground truth for maps in an .npz or an MCAP recording")
    p.add_argument("--run-dir", required=True)
    p.add_argument("input", help='.npz with "map" (N, H, W, 27), optional "labels", "observed" (e.g. a dataset shard), '
                                 'or an .mcap recording (accumulated as `rsmp accumulate` does, default topics)')
    p.add_argument("--out", default=None, help="PNG path (default RUN_DIR/predictions/<input name>.png)")
    p.add_argument("--start", type=int, default=0, help="first map")
    p.add_argument("--count", type=int, default=4, help="number of maps (rows)")
    p.set_defaults(run=run_predict)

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


def run_train(args) -> None:
    from rsmp_jax.train.config import load_config
    from rsmp_jax.train.loop import train

    if args.coordinator:
        import jax

        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    summary = train(load_config(args.config), args.run_dir, progress=not args.no_progress)
    if "loss" in summary:
        speed = f", {summary['maps_per_s']:.1f} maps/s" if "maps_per_s" in summary else ""
        print(f"{args.run_dir}: step {summary['step']} of {summary['total_steps']}, loss {summary['loss']:.4f}{speed}")


def run_eval(args) -> None:
    from rsmp_jax.eval.report import per_class_table
    from rsmp_jax.eval.run import evaluate_run, metrics_path

    result = evaluate_run(args.run_dir, args.split, batch_size=args.batch_size)
    sys.stdout.write(per_class_table(result, f"{result['config']} on {args.split}"))
    print(f"\nwrote {metrics_path(args.run_dir, args.split)} and its .md")


def run_predict(args) -> None:
    from pathlib import Path

    import jax
    import numpy as np

    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.figures import read_maps, save_panels
    from rsmp_jax.train.loop import load_trained

    config, model, params, state, _ = load_trained(args.run_dir)
    if args.input.endswith(".mcap"):
        from rsmp_jax.mapping.recording import recording_maps

        data = recording_maps(args.input, mapping={})[0]
    else:
        data = read_maps(args.input)
    if list(data["map"].shape[1:]) != config["data"]["map_shape"]:
        raise UserError(f"{args.input}: maps are {list(data['map'].shape[1:])}, the run expects {config['data']['map_shape']}")
    chosen = slice(args.start, args.start + args.count)
    data = {k: v[chosen] for k, v in data.items()}
    if not len(data["map"]):
        raise UserError(f"{args.input}: no maps from index {args.start} (it holds fewer)")
    maps = data["map"].astype(np.float32)
    maps /= maps.sum(axis=-1, keepdims=True)  # shards store float16, which rounds each cell's sum
    logits, _, _ = jax.jit(lambda p, s, m: model.apply(p, s, m, train=False))(params, state, maps)
    out = Path(args.out) if args.out else Path(args.run_dir) / "predictions" / f"{Path(args.input).stem}.png"
    save_panels(out, maps, np.asarray(logits).argmax(axis=-1), labels=data.get("labels"), observed=data.get("observed"))
    print(f"wrote {out}")


def run_tables(args) -> None:
    from rsmp_jax.eval.tables import write_tables
    from rsmp_jax.configs import load_attribute

    for path in write_tables(load_attribute(args.tables, "TABLES"), args.runs, args.protocol, args.out):
        print(f"wrote {path}")


def run_ablation(args) -> None:
    from rsmp_jax.train.ablation import run_ablation as run

    for path in run(args.protocol, args.runs, experiments=args.experiments, out_dir=args.out,
                    progress=not args.no_progress):
        print(f"wrote {path}")
