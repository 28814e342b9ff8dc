"""Simulated episodes on disk: a split's episodes as MCAP files (`rsmp simulate`), and their previews.

    simulate_split("train", 100, "data/episodes", per_scene=10, config=SimConfig(), workers=2)
        -> (episodes in the folder, how many were there already)

Episode i of a split is DIR/<split>_<i:06d>.mcap, made as `rsmp_jax.sim.plan.episode_plan`
numbers it, so any subset can be (re)made independently. A re-run skips episodes whose file
exists; files appear only complete (rsmp_jax.data.mcap_io writes atomically). Workers
(rsmp_jax.workers) each take whole scenes. DIR/simulate.json records each split's settings
(episodes per scene, SimConfig); a re-run with other settings is refused (UserError naming the
first difference) once the folder holds an episode of the split, so a folder never mixes episodes
of two settings (settings recorded by a start that failed before its first episode are replaced).
A folder of episodes made before simulate.json existed is checked by its first episode's steps and
image size. A run holds the folder's lock (rsmp_jax.locks), whose taking deletes the temporaries of
killed writers.
"""

import dataclasses
import json
import os
from pathlib import Path

from rsmp_jax import locks
from rsmp_jax.configs import first_difference
from rsmp_jax.data.mcap_io import read_episode, write_episode
from rsmp_jax.errors import UserError
from rsmp_jax.files import remove_stale_temporaries, write_json
from rsmp_jax.sim.plan import episode_plan

SETTINGS = "simulate.json"


def episode_path(out, split: str, index: int) -> str:
    return os.path.join(out, f"{split}_{index:06d}.mcap")


def simulate_split(split: str, episodes: int, out, per_scene: int, config, workers: int = 1) -> tuple:
    """Write the first `episodes` episodes of `split` into the folder `out` (SimConfig `config`)."""
    plan = episode_plan(split, episodes, per_scene)
    with locks.hold(out, "episode folder"):
        remove_stale_temporaries(out)
        claim_settings(out, split, per_scene, config)
        jobs = {}
        for index, scene_seed, seed in plan:
            path = episode_path(out, split, index)
            if not os.path.exists(path):
                jobs.setdefault(scene_seed, []).append((path, seed))
        done = len(plan) - sum(len(v) for v in jobs.values())
        _run_jobs([(s, todo, config) for s, todo in jobs.items()], workers, done, len(plan))
    return len(plan), done


def claim_settings(out, split: str, per_scene: int, config) -> None:
    """Record `split`'s settings in out/simulate.json, or check them against those recorded."""
    path = Path(out) / SETTINGS
    settings = json.loads(json.dumps({"episodes_per_scene": per_scene, "sim": dataclasses.asdict(config)}))
    recorded = {}
    if path.is_file():
        try:
            recorded = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise UserError(f"{path}: not valid JSON ({err}); restore it or choose another --out") from None
    existing = sorted(Path(out).glob(f"{split}_*.mcap"))
    if split in recorded and existing:
        if recorded[split] != settings:
            raise UserError(f"{out}: its {split} episodes were simulated with other settings "
                            f"({first_difference(recorded[split], settings, ('there', 'now'))}); "
                            "use the same settings, or another --out")
        return
    if existing and split not in recorded:  # made before simulate.json: compare what the first episode shows
        episode = read_episode(str(existing[0]))
        shown = {"steps": episode.steps, "size": list(episode.depth.shape[1:])}
        wanted = {"steps": config.steps, "size": [config.camera.height, config.camera.width]}
        if shown != wanted:
            raise UserError(f"{existing[0]}: {shown['steps']} steps of {shown['size'][1]}x{shown['size'][0]} images, "
                            f"but this run makes {wanted['steps']} steps of {wanted['size'][1]}x{wanted['size'][0]}; "
                            "use the same settings, or another --out")
    write_json(path, {**recorded, split: settings}, sort_keys=True)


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
