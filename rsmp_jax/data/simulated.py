"""Simulated episodes on disk: a split's episodes as MCAP files (`rsmp simulate`), and their previews.

    simulate_split("train", 100, "data/episodes", per_scene=10, config=SimConfig(), workers=2)
        -> (episodes in the folder, how many were there already)

Episode i of a split is DIR/<split>_<i:06d>.mcap, made as `rsmp_jax.sim.plan.episode_plan`
numbers it, so any subset can be (re)made independently. A re-run skips episodes whose file
exists; files appear only complete (rsmp_jax.data.mcap_io writes atomically). Workers
(rsmp_jax.workers) each take whole scenes.
"""

import os

from rsmp_jax.data.mcap_io import read_episode, write_episode
from rsmp_jax.sim.plan import episode_plan


def episode_path(out, split: str, index: int) -> str:
    return os.path.join(out, f"{split}_{index:06d}.mcap")


def simulate_split(split: str, episodes: int, out, per_scene: int, config, workers: int = 1) -> tuple:
    """Write the first `episodes` episodes of `split` into the folder `out` (SimConfig `config`)."""
    plan = episode_plan(split, episodes, per_scene)
    jobs = {}
    for index, scene_seed, seed in plan:
        path = episode_path(out, split, index)
        if not os.path.exists(path):
            jobs.setdefault(scene_seed, []).append((path, seed))
    done = len(plan) - sum(len(v) for v in jobs.values())
    _run_jobs([(s, todo, config) for s, todo in jobs.items()], workers, done, len(plan))
    return len(plan), done


def _simulate_scene(job) -> int:
    """Worker: one scene's episodes [(path, episode seed)], written as they finish. -> count."""
    from rsmp_jax.sim.generate import generate_scene
    from rsmp_jax.sim.simulate import simulate_episode

    scene_seed, todo, config = job
    scene = generate_scene(scene_seed)
    for path, seed in todo:
        write_episode(path, simulate_episode(scene, seed, config))
    return len(todo)


def _run_jobs(jobs, workers, done, total) -> None:
    from tqdm import tqdm

    from rsmp_jax.workers import worker_pool

    with tqdm(total=total, initial=done, unit="episode", desc="simulate") as bar:
        if workers == 1 or len(jobs) <= 1:
            for job in jobs:
                bar.update(_simulate_scene(job))
            return
        with worker_pool(workers) as pool:
            for count in pool.imap_unordered(_simulate_scene, jobs):
                bar.update(count)


def preview_recording(episode_file, png) -> None:
    """PNG of a recording: its scene map (when the recorded scene seed is one of ours), trajectory, frames."""
    from rsmp_jax.sim.generate import generate_scene
    from rsmp_jax.sim.preview import write_preview
    from rsmp_jax.sim.scene import split_of_seed

    episode = read_episode(episode_file)
    scene = None
    if episode.scene_seed >= 0:
        try:
            split_of_seed(episode.scene_seed)
            scene = generate_scene(episode.scene_seed)
        except ValueError:
            scene = None  # not one of our seeds: show the trajectory alone
    write_preview(png, scene, episode)
