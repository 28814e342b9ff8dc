"""`rsmp build-dataset` and `rsmp accumulate` (see docs/mapping.md).

    rsmp build-dataset --protocol cpu --out data/maps/cpu --workers 2
    rsmp build-dataset --for experiments/cpu_wide.py --workers 2   # the dataset a training config reads
    rsmp build-dataset --protocol control --out data/maps/control  # the relational control benchmark
    rsmp accumulate RECORDING.mcap --out DIR [--protocol cpu] [--mpcat40] [--depth-topic ...]
"""

from pathlib import Path

from rsmp_jax.classes import NAMES
from rsmp_jax.data.recording_options import add_recording_arguments

NUM_CLASSES = len(NAMES)


def register(subparsers) -> None:
    p = subparsers.add_parser("build-dataset", help="episodes -> accumulated maps + ground truth, sharded per split")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--protocol", help="a protocol of --protocols: smoke, cpu or paper (with --out), or a control "
                                          "protocol (control: the relational control benchmark, docs/control.md)")
    which.add_argument("--for", dest="for_config", metavar="CONFIG",
                       help="build the dataset the training config CONFIG (e.g. experiments/cpu_wide.py) reads: "
                            "--out is its data root data/maps/<protocol>; nothing to do once that holds a finished dataset")
    p.add_argument("--out", help="dataset folder (resumes an interrupted build of the same protocol)")
    p.add_argument("--source", default="sim", help="'sim' (simulate the episodes) or a folder of MCAP episodes")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--protocols", default=None, help="protocol file (default experiments/datasets.py)")
    p.set_defaults(run=run_build_dataset)

    p = subparsers.add_parser("accumulate", help="accumulated semantic maps of your own MCAP recording (npz + PNG)")
    p.add_argument("recording", help="MCAP file with depth, semantic, CameraInfo, pose and static-TF topics")
    p.add_argument("--out", required=True, help="folder for maps.npz, maps.png and final.png; or an .mcap path: "
                                                "the maps as nav_msgs/OccupancyGrid and foxglove.Grid in the world "
                                                "frame (docs/mapping.md)")
    p.add_argument("--every", type=int, default=1, help="draw every k-th step in maps.png (at most 16 rows)")
    add_recording_arguments(p)
    p.set_defaults(run=run_accumulate)


def run_build_dataset(args) -> None:
    import time

    from rsmp_jax.data.build import build_dataset
    from rsmp_jax.data.control_protocols import find_control_protocol
    from rsmp_jax.data.plan import load_protocol
    from rsmp_jax.errors import UserError
    from rsmp_jax.files import check_writable

    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if args.for_config is not None:
        if args.out is not None:
            raise UserError("--for: the dataset folder is the config's data root; leave out --out")
        args.protocol, args.out = _dataset_of_config(args.for_config, args.protocols)
        if (Path(args.out) / "manifest.json").is_file():
            print(f"{args.out}: already holds a finished dataset (manifest.json), the one {args.for_config} reads")
            return
    elif args.out is None:
        raise UserError("--protocol: say where the dataset goes with --out")
    if args.source != "sim" and Path(args.source).resolve() == Path(args.out).resolve():
        raise UserError(f"--out {args.out}: is the --source folder; the dataset goes into a folder of its own")
    check_writable(args.out, "--out", folder=True)
    control = find_control_protocol(args.protocol, args.protocols)
    protocol = control or load_protocol(args.protocol, args.protocols)
    if control is None:  # a control dataset is drawn, not simulated: no camera or canvas to bound
        check_protocol_memory(protocol, f"--protocol {args.protocol}", args.workers)
    start = time.perf_counter()
    manifest = build_dataset(protocol, args.out, args.source, args.workers)
    splits = manifest["splits"]
    size = sum(s["bytes"] for split in splits.values() for s in split["shards"])
    print(f"{args.out}: " + ", ".join(f"{n} {s['num_maps']}" for n, s in splits.items())
          + f" maps, {size / 1e6:.1f} MB, {time.perf_counter() - start:.0f} s; see {args.out}/stats.md")


def check_protocol_memory(protocol: dict, where: str, workers: int = 1) -> None:
    """UserError when one worker's episode (the protocol's camera and steps) and its map canvas (at
    most max_canvas_size cells a side, float32 per class, twice: evidence and posterior) with the
    episode's maps, times `workers`, could not fit in memory."""
    from rsmp_jax.checks import check_memory
    from rsmp_jax.data.plan import sampled_steps
    from rsmp_jax.mapping.config import MapConfig
    from rsmp_jax.sim.memory import episode_memory
    from rsmp_jax.sim.simulate import sim_config

    sim, mapping = sim_config(protocol["sim"]), MapConfig(**protocol["mapping"])
    maps = len(sampled_steps(protocol, sim.steps)) * mapping.map_size ** 2 * NUM_CLASSES * 4
    check_memory(workers * (episode_memory(sim.camera.width, sim.camera.height, sim.steps)
                            + canvas_memory(protocol["mapping"]) + maps),
                 f"{where}: camera {sim.camera.width}x{sim.camera.height}, {sim.steps} steps, maps of "
                 f"{mapping.map_size}^2 cells on a canvas of up to {mapping.max_canvas_size}^2, {workers} worker(s)",
                 "make them smaller")


def canvas_memory(mapping: dict) -> int:
    """Bytes of an accumulator's canvas at its largest (max_canvas_size cells a side, float32 per
    class, twice: evidence and posterior)."""
    from rsmp_jax.mapping.config import MapConfig

    return 2 * MapConfig(**mapping).max_canvas_size ** 2 * NUM_CLASSES * 4


def _dataset_of_config(spec: str, protocols) -> tuple:
    """(dataset protocol, folder) of the training config `spec`: its data root, data/maps/<protocol>."""
    from rsmp_jax.data.control_protocols import folder_protocol
    from rsmp_jax.data.dataset import build_command
    from rsmp_jax.errors import UserError
    from rsmp_jax.train.config import load_config

    root = load_config(spec)["data"]["root"]
    protocol = folder_protocol(root, protocols)
    if protocol is None:
        raise UserError(f"--for {spec}: its data root {root} does not name a dataset protocol "
                        f"(data/maps/<protocol>); build it with {build_command(root, protocols)}")
    return protocol, root


def run_accumulate(args) -> None:
    from rsmp_jax.checks import check_memory
    from rsmp_jax.data.recording import accumulate_recording
    from rsmp_jax.data.recording_options import recording_options
    from rsmp_jax.files import check_writable

    mcap_out = args.out.endswith(".mcap")
    check_writable(args.out, "--out", folder=not mcap_out, inputs=[args.recording])
    for name in () if mcap_out else ("maps.npz", "maps.png", "final.png"):
        check_writable(Path(args.out) / name, "--out", folder=False, inputs=[args.recording])
    options = recording_options(args)
    check_memory(canvas_memory(options["mapping"]), f"--protocol {args.protocol}: a canvas of up to "
                 f"{options['mapping'].get('max_canvas_size', 'the default')} cells a side", "make it smaller")
    summary = accumulate_recording(args.recording, args.out, every=args.every, **options)
    agreement = summary.get("observed_agreement")
    written = summary.get("mcap") or f"{summary['npz']}, {summary['png']}"
    print(f"{args.recording}: {summary['steps']} steps -> {written}; observed "
          f"{100 * summary['observed_fraction_last']:.1f}% of the last map"
          + ("" if agreement is None else f", argmax = ground truth on {100 * agreement:.1f}% of observed cells"))
