"""What a map dataset holds: its protocol, and its shards as tasks, from the simulator or from MCAP files.

    load_protocol(name, path=None) -> the protocol (plain data) of experiments/datasets.py
    sim_plan(protocol, split)   -> [[{"id", "scene_seed", "episode_seed", "cap"}, ...] per shard]
    mcap_plan(protocol, folder) -> {split: [[{"id", "file", "cap": None}, ...] per shard]}

Sim episodes: episode j of a split is the one `rsmp simulate` makes (rsmp_jax.sim.plan:
scene `scene_seeds(split, .)[j // episodes_per_scene]`, episode seed `scene_seed * 1000 + j %
episodes_per_scene`); shard s holds episodes [s E, (s + 1) E) with E = episodes_per_shard; "cap"
bounds the samples an episode may still give, so a split holds exactly protocol["maps"][split].
Everything is deterministic in the protocol.
"""

import math
from pathlib import Path

from tqdm import tqdm

from rsmp_jax.errors import UserError
from rsmp_jax.sim.plan import episode_plan

SPLITS = ("train", "val", "test")
SAMPLINGS = ("end", "last", "step")


def load_protocol(name: str, path=None) -> dict:
    """Dataset protocol `name` of the protocol file `path` (default experiments/datasets.py) as plain data."""
    from rsmp_jax.configs import experiments_file, load_config

    return load_config(f"{path or experiments_file('datasets.py')}:{name}", where="--protocol")


def sampled_steps(protocol: dict, steps: int) -> list:
    """The steps of a `steps`-step episode that become samples: protocol["sampling"] "end" (the last),
    "last" (the last protocol["last_steps"], as the authors' loader feeds the last 4), "step" (all)."""
    sampling = protocol["sampling"]
    if sampling not in SAMPLINGS:
        raise UserError(f"protocol {protocol['name']}: sampling must be one of {', '.join(SAMPLINGS)}, got {sampling!r}")
    if sampling == "step":
        return list(range(steps))
    last = protocol.get("last_steps") if sampling == "last" else 1
    if not isinstance(last, int) or isinstance(last, bool) or last < 1:
        raise UserError(f"protocol {protocol['name']}: sampling 'last' needs last_steps >= 1, got {last!r}")
    return list(range(max(0, steps - last), steps))


def sim_plan(protocol: dict, split: str) -> list:
    """The split's shards as tasks: lists of {"id", "scene_seed", "episode_seed", "cap"}."""
    per_episode = len(sampled_steps(protocol, protocol["sim"]["steps"]))
    n_maps = protocol["maps"][split]
    n_episodes = math.ceil(n_maps / per_episode)
    # The same episodes as `rsmp simulate --split SPLIT --episodes-per-scene E` writes.
    episodes = [{"id": j, "scene_seed": scene_seed, "episode_seed": episode_seed, "cap": n_maps - j * per_episode}
                for j, scene_seed, episode_seed in episode_plan(split, n_episodes, protocol["episodes_per_scene"])]
    size = protocol["episodes_per_shard"]
    return [episodes[i:i + size] for i in range(0, n_episodes, size)]


def mcap_plan(protocol: dict, folder: Path) -> dict:
    """{split: shard tasks} over the MCAP files of `folder`: <split>/*.mcap, else <split>_*.mcap,
    else every *.mcap split by the scene seed it records."""
    from rsmp_jax.data.mcap_io import read_episode
    from rsmp_jax.sim.scene import split_of_seed

    if not folder.is_dir():
        raise UserError(f"--source {folder}: no such folder (expected 'sim' or a folder of .mcap files)")
    files = {split: sorted((folder / split).glob("*.mcap")) for split in SPLITS}
    if not any(files.values()):  # `rsmp simulate` names its files <split>_<index>.mcap
        files = {split: sorted(folder.glob(f"{split}_*.mcap")) for split in SPLITS}
    if not any(files.values()):
        flat = sorted(folder.glob("*.mcap"))
        if not flat:
            raise UserError(f"--source {folder}: no .mcap files (in it or in {'/'.join(SPLITS)} subfolders)")
        files = {split: [] for split in SPLITS}
        for path in tqdm(flat, desc="reading scene seeds", unit="file"):
            seed = read_episode(path).scene_seed
            try:
                files[split_of_seed(seed)].append(path)
            except ValueError:
                raise UserError(f"{path}: scene seed {seed} belongs to no split") from None
    size = protocol["episodes_per_shard"]
    plan = {}
    for split, paths in files.items():
        episodes = [{"id": j, "file": str(p), "cap": None} for j, p in enumerate(paths)]
        plan[split] = [episodes[i:i + size] for i in range(0, len(episodes), size)]
    return plan
