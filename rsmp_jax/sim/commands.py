"""`rsmp simulate` and `rsmp preview`: episodes as MCAP files, and a PNG to look at.

  rsmp simulate --split train --episodes N --out DIR [--episodes-per-scene 10] [--workers K]
                [--steps 10] [--size 128] [--pitch 0] [--pose-noise M] [--depth-noise R]
                [--preview PNG]
  rsmp preview EPISODE.mcap --out PNG

Episode i of a split is DIR/<split>_<i:06d>.mcap, recorded in scene i // episodes-per-scene of
`scene_seeds(split, ...)` with episode seed scene_seed * 1000 + i % episodes-per-scene, so any
subset of episodes can be (re)made independently. A re-run skips episodes whose file exists;
files appear only complete (temporary name, then rename). Workers are separate processes
(spawned, one XLA thread each), each taking whole scenes.
"""

import math
import os
import tempfile

from rsmp_jax.errors import UserError

_MAX_PER_SCENE = 1000


def register(subparsers) -> None:
    sim = subparsers.add_parser("simulate", help="simulate episodes into MCAP files",
                                description=__doc__.splitlines()[0])
    sim.add_argument("--split", required=True, help="train, val or test (disjoint scene seeds)")
    sim.add_argument("--episodes", type=int, required=True, help="number of episodes")
    sim.add_argument("--out", required=True, help="output folder")
    sim.add_argument("--episodes-per-scene", type=int, default=10)
    sim.add_argument("--workers", type=int, default=1, help="parallel processes")
    sim.add_argument("--steps", type=int, default=10, help="observations per episode")
    sim.add_argument("--size", type=int, default=128, help="image width and height, pixels")
    sim.add_argument("--pitch", type=float, default=0.0, help="camera pitch, degrees down")
    sim.add_argument("--pose-noise", type=float, default=0.0, help="per-step odometry drift std, metres")
    sim.add_argument("--depth-noise", type=float, default=0.0, help="relative depth noise std")
    sim.add_argument("--preview", help="also write this PNG of the first episode")
    sim.set_defaults(run=run_simulate)
    pre = subparsers.add_parser("preview", help="PNG of an episode: scene map, trajectory, frames")
    pre.add_argument("episode", help="an episode .mcap file")
    pre.add_argument("--out", required=True, help="PNG to write")
    pre.set_defaults(run=run_preview)


def _check_writable(path: str, what: str, folder: bool) -> None:
    """Raise UserError unless `path` (a folder, or a file's folder) can be created or written."""
    target = os.path.abspath(path)
    if folder and os.path.exists(target) and not os.path.isdir(target):
        raise UserError(f"{what} {path}: exists and is not a folder")
    if not folder and os.path.isdir(target):
        raise UserError(f"{what} {path}: is a folder")
    probe = target if folder else os.path.dirname(target)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    try:  # the only honest test (permissions, read-only mounts, root): create and drop a file
        if not os.path.isdir(probe):
            raise NotADirectoryError(probe)
        tempfile.TemporaryFile(dir=probe).close()
    except OSError:
        raise UserError(f"{what} {path}: not writable ({probe} does not accept new files)") from None


def _make_folder(path: str) -> None:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise UserError(f"--out {path}: cannot create the folder ({err.strerror})") from None


def _config(args):
    from rsmp_jax.sim.episode import SimConfig
    from rsmp_jax.sim.render import Camera

    return SimConfig(camera=Camera(width=args.size, height=args.size, pitch=math.radians(args.pitch)),
                     steps=args.steps, pose_noise_m=args.pose_noise, depth_noise=args.depth_noise)


def episode_plan(split: str, episodes: int, per_scene: int) -> list:
    """[(episode index, scene seed, episode seed)] of a split's first `episodes` episodes."""
    from rsmp_jax.sim.scene import scene_seeds

    seeds = scene_seeds(split, -(-episodes // per_scene))
    return [(i, seeds[i // per_scene], seeds[i // per_scene] * _MAX_PER_SCENE + i % per_scene)
            for i in range(episodes)]


def episode_path(out: str, split: str, index: int) -> str:
    return os.path.join(out, f"{split}_{index:06d}.mcap")


def _simulate_scene(job):
    """Worker: one scene's episodes [(path, episode seed)], written as they finish. -> count."""
    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.sim.episode import simulate_episode
    from rsmp_jax.sim.scene import generate_scene

    scene_seed, todo, config = job
    scene = generate_scene(scene_seed)
    for path, seed in todo:
        write_episode(path, simulate_episode(scene, seed, config))
    return len(todo)


def _single_thread_xla():
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()


def run_simulate(args):
    from rsmp_jax.sim.scene import scene_seeds

    scene_seeds(args.split, 0)  # validates the split name
    for name, value, low in (("--episodes", args.episodes, 0), ("--episodes-per-scene", args.episodes_per_scene, 1),
                             ("--workers", args.workers, 1), ("--steps", args.steps, 1), ("--size", args.size, 8)):
        if value < low:
            raise UserError(f"{name}: must be at least {low}, got {value}")
    if args.episodes_per_scene > _MAX_PER_SCENE:
        raise UserError(f"--episodes-per-scene: at most {_MAX_PER_SCENE}, got {args.episodes_per_scene}")
    if not 0.0 <= args.pitch < 60.0:
        raise UserError(f"--pitch: must be in [0, 60) degrees, got {args.pitch}")
    if args.pose_noise < 0 or args.depth_noise < 0:
        raise UserError("--pose-noise and --depth-noise must not be negative")
    _check_writable(args.out, "--out", folder=True)
    if args.preview:
        _check_writable(args.preview, "--preview", folder=False)
    config = _config(args)
    plan = episode_plan(args.split, args.episodes, args.episodes_per_scene)
    _make_folder(args.out)
    jobs = {}
    for index, scene_seed, seed in plan:
        path = episode_path(args.out, args.split, index)
        if not os.path.exists(path):
            jobs.setdefault(scene_seed, []).append((path, seed))
    done = len(plan) - sum(len(v) for v in jobs.values())
    _run_jobs([(s, todo, config) for s, todo in jobs.items()], args.workers, done, len(plan))
    if args.preview and plan:
        _preview(episode_path(args.out, args.split, 0), args.preview)
    print(f"{len(plan)} episodes in {args.out} ({done} already there)")


def _run_jobs(jobs, workers, done, total):
    from tqdm import tqdm

    with tqdm(total=total, initial=done, unit="episode", desc="simulate") as bar:
        if workers == 1 or len(jobs) <= 1:
            for job in jobs:
                bar.update(_simulate_scene(job))
            return
        import concurrent.futures as cf
        import multiprocessing

        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_single_thread_xla) as pool:
            for count in (f.result() for f in cf.as_completed([pool.submit(_simulate_scene, j) for j in jobs])):
                bar.update(count)


def _preview(episode_file: str, png: str) -> None:
    from rsmp_jax.data.mcap_io import read_episode
    from rsmp_jax.sim.preview import write_preview
    from rsmp_jax.sim.scene import generate_scene, split_of_seed

    episode = read_episode(episode_file)
    scene = None
    if episode.scene_seed >= 0:
        try:
            split_of_seed(episode.scene_seed)
            scene = generate_scene(episode.scene_seed)
        except ValueError:
            scene = None  # not one of our seeds: show the trajectory alone
    write_preview(png, scene, episode)


def run_preview(args):
    _check_writable(args.out, "--out", folder=False)
    _preview(args.episode, args.out)
    print(f"wrote {args.out}")

