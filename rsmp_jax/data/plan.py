"""What a map dataset holds: its protocol, and its shards as tasks, from the simulator or from MCAP files.

    load_protocol(name, path=None) -> the protocol (plain data) of experiments/datasets.py
    protocol_of_folder(root)    -> the protocol a training config's data root names (data/maps/<name>), or None
    sim_plan(protocol, split)   -> [[{"id", "scene_seed", "episode_seed", "cap"}, ...] per shard]
    mcap_plan(protocol, folder) -> {split: [[{"id", "file", "sha256", "cap": None}, ...] per shard]}

Sim episodes: episode j of a split is the one `rsmp simulate` makes (rsmp_jax.sim.plan:
scene `scene_seeds(split, .)[j // episodes_per_scene]`, episode seed `scene_seed * 1000 + j %
episodes_per_scene`); shard s holds episodes [s E, (s + 1) E) with E = episodes_per_shard; "cap"
bounds the samples an episode may still give, so a split holds exactly protocol["maps"][split].
Everything is deterministic in the protocol.

MCAP episodes: a file's split is the split of the scene seed it records (`sim.scene.split_of_seed`);
a file whose folder or name says another split, or that records no scene seed (its ground truth
comes from regenerating the scene), is refused. Each task names its files with their sha256, so a
shard made from other bytes (the folder changed since) is never taken as done.
"""

import math
from pathlib import Path

from tqdm import tqdm

from rsmp_jax.errors import UserError
from rsmp_jax.sim.plan import episode_plan

SPLITS = ("train", "val", "test")
SAMPLINGS = ("end", "last", "step")


def load_protocol(name: str, path=None) -> dict:
    """Dataset protocol `name` of the protocol file `path` (default experiments/datasets.py) as plain
    data, checked (`check_protocol`)."""
    from rsmp_jax.configs import experiments_file, load_config

    protocol = load_config(f"{path or experiments_file('datasets.py')}:{name}", where="--protocol")
    check_protocol(protocol, f"--protocol {name}")
    return protocol


def protocol_of_folder(root, path=None):
    """The name of the dataset protocol that a training config's data root names by this project's
    convention, data/maps/<protocol> (the folder's own name), or None when that name is no protocol
    of the protocol file `path` (default experiments/datasets.py)."""
    name = Path(root).name
    try:
        load_protocol(name, path)
    except UserError:
        return None
    return name


def check_protocol(protocol, where: str) -> None:
    """UserError naming the first missing key or bad value of a protocol: maps per split (ints >= 0),
    sampling, episodes per scene / shard (>= 1), and the sim and mapping sections (which must build
    a SimConfig and a MapConfig)."""
    from rsmp_jax.mapping.config import MapConfig
    from rsmp_jax.sim.simulate import sim_config

    if not isinstance(protocol, dict):
        raise UserError(f"{where}: a protocol must be a dict, got {type(protocol).__name__}")
    for key in ("name", "maps", "sim", "mapping", "sampling", "episodes_per_scene", "episodes_per_shard"):
        if key not in protocol:
            raise UserError(f"{where}: protocol misses key '{key}'")
    maps = protocol["maps"]
    if not (isinstance(maps, dict) and set(maps) == set(SPLITS)
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in maps.values())):
        raise UserError(f"{where}: 'maps' must give an int >= 0 for each of {', '.join(SPLITS)}, got {maps!r}")
    if protocol["sampling"] not in SAMPLINGS:
        raise UserError(f"{where}: 'sampling' must be one of {', '.join(SAMPLINGS)}, got {protocol['sampling']!r}")
    sampled_steps(protocol, 1)  # 'last' needs last_steps
    for key in ("episodes_per_scene", "episodes_per_shard"):
        value = protocol[key]
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise UserError(f"{where}: '{key}' must be an int >= 1, got {value!r}")
    for key, build in (("sim", sim_config), ("mapping", lambda plain: MapConfig(**plain))):
        try:
            build(protocol[key])
        except (TypeError, ValueError) as err:
            raise UserError(f"{where}: '{key}': {err}") from None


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
    from rsmp_jax.data.mcap_io import scene_seed
    from rsmp_jax.data.shards import sha256
    from rsmp_jax.sim.scene import split_of_seed

    if not folder.is_dir():
        raise UserError(f"--source {folder}: no such folder (expected 'sim' or a folder of .mcap files)")
    files = {split: sorted((folder / split).glob("*.mcap")) for split in SPLITS}
    if not any(files.values()):  # `rsmp simulate` names its files <split>_<index>.mcap
        files = {split: sorted(folder.glob(f"{split}_*.mcap")) for split in SPLITS}
    named = any(files.values())
    if not named:
        files = {split: [] for split in SPLITS}
        files[None] = sorted(folder.glob("*.mcap"))
        if not files[None]:
            raise UserError(f"--source {folder}: no .mcap files (in it or in {'/'.join(SPLITS)} subfolders)")
    episodes = {split: [] for split in SPLITS}
    for filed, paths in files.items():
        for path in tqdm(paths, desc=f"checking {filed or 'unsorted'} files", unit="file", disable=len(paths) < 100):
            seed = scene_seed(str(path))
            if seed < 0:
                raise UserError(f"{path}: records no scene seed (metadata rsmp_episode); the ground truth "
                                "comes from the simulator's scene, so only `rsmp simulate` recordings can be used")
            try:
                split = split_of_seed(seed)
            except ValueError:
                raise UserError(f"{path}: scene seed {seed} belongs to no split") from None
            if filed is not None and split != filed:
                raise UserError(f"{path}: filed as {filed}, but its scene seed {seed} is a {split} scene; move or "
                                "rename it (splits must not share scenes)")
            episodes[split].append({"file": str(path), "sha256": sha256(path), "cap": None})
    size = protocol["episodes_per_shard"]
    plan = {}
    for split, refs in episodes.items():
        refs = [{"id": j, **ref} for j, ref in enumerate(refs)]
        plan[split] = [refs[i:i + size] for i in range(0, len(refs), size)]
    return plan
