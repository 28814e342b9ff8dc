"""`rsmp simulate` and `rsmp preview`: episodes as MCAP files, and a PNG to look at.

  rsmp simulate --split train --episodes N --out DIR [--episodes-per-scene 10] [--workers K]
                [--steps 10] [--size 128] [--pitch 0] [--pose-noise M] [--depth-noise R]
                [--preview PNG]
  rsmp preview EPISODE.mcap --out PNG

Episode i of a split is DIR/<split>_<i:06d>.mcap, recorded in scene i // episodes-per-scene of
`scene_seeds(split, ...)` with episode seed scene_seed * 1000 + i % episodes-per-scene
(rsmp_jax.sim.plan), so any subset of episodes can be (re)made independently. A re-run skips
episodes whose file exists; files appear only complete. The work is rsmp_jax.data.simulated's.
"""

import math

from rsmp_jax.errors import UserError
from rsmp_jax.files import check_writable, make_folder
from rsmp_jax.sim.memory import episode_memory
from rsmp_jax.sim.plan import MAX_PER_SCENE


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


def _config(args):
    from rsmp_jax.sim.render import Camera
    from rsmp_jax.sim.simulate import SimConfig

    return SimConfig(camera=Camera(width=args.size, height=args.size, pitch=math.radians(args.pitch)),
                     steps=args.steps, pose_noise_m=args.pose_noise, depth_noise=args.depth_noise)


def run_simulate(args):
    from rsmp_jax.checks import check_memory
    from rsmp_jax.data.simulated import episode_path, preview_recording, simulate_split
    from rsmp_jax.sim.scene import scene_seeds

    scene_seeds(args.split, 0)  # validates the split name
    for name, value, low in (("--episodes", args.episodes, 0), ("--episodes-per-scene", args.episodes_per_scene, 1),
                             ("--workers", args.workers, 1), ("--steps", args.steps, 1), ("--size", args.size, 8)):
        if value < low:
            raise UserError(f"{name}: must be at least {low}, got {value}")
    if args.episodes_per_scene > MAX_PER_SCENE:
        raise UserError(f"--episodes-per-scene: at most {MAX_PER_SCENE}, got {args.episodes_per_scene}")
    if not 0.0 <= args.pitch < 60.0:
        raise UserError(f"--pitch: must be in [0, 60) degrees, got {args.pitch}")
    if args.pose_noise < 0 or args.depth_noise < 0:
        raise UserError("--pose-noise and --depth-noise must not be negative")
    check_memory(args.workers * episode_memory(args.size, args.size, args.steps), f"--size {args.size} --steps {args.steps} --workers {args.workers}", "lower --size (or --steps, --workers)")
    check_writable(args.out, "--out", folder=True)
    if args.preview:
        check_writable(args.preview, "--preview", folder=False, inputs=[episode_path(args.out, args.split, 0)])
    config = _config(args)
    make_folder(args.out)
    total, done = simulate_split(args.split, args.episodes, args.out, args.episodes_per_scene, config, args.workers)
    if args.preview and total:
        preview_recording(episode_path(args.out, args.split, 0), args.preview)
    print(f"{total} episodes in {args.out} ({done} already there)")


def run_preview(args):
    from rsmp_jax.data.simulated import preview_recording

    from rsmp_jax.checks import check_input_file

    check_input_file(args.episode, "an episode .mcap file")
    check_writable(args.out, "--out", folder=False, inputs=[args.episode])
    preview_recording(args.episode, args.out)
    print(f"wrote {args.out}")
