"""Which episodes a split holds: the numbering shared by `rsmp simulate` and `rsmp build-dataset`.

Episode i of a split is recorded in scene i // per_scene of `scene_seeds(split, ...)` with episode
seed scene_seed * MAX_PER_SCENE + i % per_scene, so any subset of episodes can be (re)made
independently and both commands make the same episodes.
"""

from rsmp_jax.sim.scene import scene_seeds

MAX_PER_SCENE = 1000


def episode_plan(split: str, episodes: int, per_scene: int) -> list:
    """[(episode index, scene seed, episode seed)] of a split's first `episodes` episodes."""
    seeds = scene_seeds(split, -(-episodes // per_scene))
    return [(i, seeds[i // per_scene], seeds[i // per_scene] * MAX_PER_SCENE + i % per_scene)
            for i in range(episodes)]
