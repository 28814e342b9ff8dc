"""The samples of one shard: episodes -> accumulated partial maps + ground-truth crops.

    shard_samples(protocol, task, Sources(protocol)) -> {"map", "labels", "observed", "episode",
                                                        "step", "scene_seed"} (keys of shards.DTYPES)

A task is one shard's list of episode references (rsmp_jax.data.plan). `Sources` simulates an
episode or reads its MCAP file, and regenerates its scene for the ground truth, caching the last
scene (consecutive episodes share scenes). Which steps become samples: `plan.sampled_steps`
(the last, the last few, or every step of each episode), at most ref["cap"] of them.
"""

import numpy as np

from rsmp_jax.data.mcap_io import read_episode
from rsmp_jax.data.plan import sampled_steps
from rsmp_jax.mapping import MapConfig
from rsmp_jax.mapping.episodes import accumulate, ground_truth, validate_episode
from rsmp_jax.sim.generate import generate_scene
from rsmp_jax.sim.simulate import sim_config, simulate_episode


class Sources:
    """Episodes and scenes for one shard task, caching the last scene (episodes share scenes)."""

    def __init__(self, protocol: dict):
        self.protocol, self.scene = protocol, None

    def scene_for(self, seed: int):
        if self.scene is None or self.scene.seed != seed:
            self.scene = generate_scene(seed)
        return self.scene

    def episode(self, ref: dict):
        if "file" in ref:
            episode = read_episode(ref["file"])
            return episode, self.scene_for(episode.scene_seed), ref["file"]
        scene = self.scene_for(ref["scene_seed"])
        episode = simulate_episode(scene, ref["episode_seed"], sim_config(self.protocol["sim"]))
        return episode, scene, f"scene {ref['scene_seed']} episode {ref['episode_seed']}"


def shard_samples(protocol: dict, task: list, sources: Sources) -> dict:
    """Accumulate every episode of a task -> the shard's arrays (keys of shards.DTYPES)."""
    config = MapConfig(**protocol["mapping"])
    parts = {k: [] for k in ("map", "labels", "observed", "episode", "step", "scene_seed")}
    for ref in task:
        episode, scene, where = sources.episode(ref)
        validate_episode(episode, where)
        cap = episode.steps if ref["cap"] is None else ref["cap"]
        steps = np.array(sampled_steps(protocol, episode.steps)[:cap])
        maps, observed = accumulate(episode, config, where)
        labels = ground_truth(scene.labels, scene.resolution, episode.poses[steps], config)
        parts["map"].append(maps[steps])
        parts["observed"].append(observed[steps])
        parts["labels"].append(labels)
        parts["episode"].append(np.full(len(steps), ref["id"]))
        parts["step"].append(steps)
        parts["scene_seed"].append(np.full(len(steps), episode.scene_seed))
    return {k: np.concatenate(v) for k, v in parts.items()}
