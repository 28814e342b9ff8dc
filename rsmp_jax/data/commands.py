"""`rsmp build-dataset` and `rsmp accumulate` (see docs/mapping.md).

    rsmp build-dataset --protocol cpu --out data/maps/cpu --workers 2
    rsmp accumulate RECORDING.mcap --out DIR [--protocol cpu] [--mpcat40] [--depth-topic ...]
"""

from rsmp_jax.data.recording_options import add_recording_arguments


def register(subparsers) -> None:
    p = subparsers.add_parser("build-dataset", help="episodes -> accumulated maps + ground truth, sharded per split")
    p.add_argument("--protocol", required=True, help="a protocol of --protocols: smoke, cpu or paper")
    p.add_argument("--out", required=True, help="dataset folder (resumes an interrupted build of the same protocol)")
    p.add_argument("--source", default="sim", help="'sim' (simulate the episodes) or a folder of MCAP episodes")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--protocols", default=None, help="protocol file (default experiments/datasets.py)")
    p.set_defaults(run=run_build_dataset)

    p = subparsers.add_parser("accumulate", help="accumulated semantic maps of your own MCAP recording (npz + PNG)")
    p.add_argument("recording", help="MCAP file with depth, semantic, CameraInfo, pose and static-TF topics")
    p.add_argument("--out", required=True, help="folder for maps.npz, maps.png and final.png")
    p.add_argument("--every", type=int, default=1, help="draw every k-th step in maps.png (at most 16 rows)")
    add_recording_arguments(p)
    p.set_defaults(run=run_accumulate)


def run_build_dataset(args) -> None:
    import time

    from rsmp_jax.data.build import build_dataset
    from rsmp_jax.data.plan import load_protocol
    from rsmp_jax.errors import UserError
    from rsmp_jax.files import check_writable

    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    check_writable(args.out, "--out", folder=True)
    start = time.perf_counter()
    manifest = build_dataset(load_protocol(args.protocol, args.protocols), args.out, args.source, args.workers)
    splits = manifest["splits"]
    size = sum(s["bytes"] for split in splits.values() for s in split["shards"])
    print(f"{args.out}: " + ", ".join(f"{n} {s['num_maps']}" for n, s in splits.items())
          + f" maps, {size / 1e6:.1f} MB, {time.perf_counter() - start:.0f} s; see {args.out}/stats.md")


def run_accumulate(args) -> None:
    from rsmp_jax.data.recording import accumulate_recording
    from rsmp_jax.data.recording_options import recording_options
    from rsmp_jax.files import check_writable

    check_writable(args.out, "--out", folder=True)
    summary = accumulate_recording(args.recording, args.out, every=args.every, **recording_options(args))
    agreement = summary.get("observed_agreement")
    print(f"{args.recording}: {summary['steps']} steps -> {summary['npz']}, {summary['png']}; observed "
          f"{100 * summary['observed_fraction_last']:.1f}% of the last map"
          + ("" if agreement is None else f", argmax = ground truth on {100 * agreement:.1f}% of observed cells"))
