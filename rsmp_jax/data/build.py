"""Building a map dataset: episodes (simulated, or MCAP files) -> accumulated maps -> shards.

`build_dataset(protocol, out, source="sim", workers=1)`: protocol is plain data from
experiments/datasets.py; source "sim" simulates the episodes, or names a folder of MCAP episodes
(`<dir>/<split>/*.mcap`, `<dir>/<split>_*.mcap` as `rsmp simulate` names them, or any `*.mcap`
split by the scene seed it records) whose ground truth comes from regenerating each episode's
scene. Returns the manifest.

Layout of `out`:
  build.json                 the protocol, source and code fingerprint this folder is being built with
  <split>/shard-00000.npz    samples (rsmp_jax.data.shards), written atomically
  <split>/shard-00000.json   its record: samples, sha256, bytes, class statistics
  manifest.json              written last: counts, seeds, config, storage, checksums, statistics
  stats.md, stats.png, preview.png   (rsmp_jax.data.stats)
Resumable: a shard counts as done when its record exists and its checksum matches, so a kill
loses at most the shards being written (one per worker); re-running the same command finishes
the set. A folder started with another protocol, source or version of the sim/mapping code is refused,
and so is a second build on a folder being built (its lock, `out/.lock`, names the holder).

Sim episodes: episode j of a split is the one `rsmp simulate` makes (`sim.commands.episode_plan`:
scene `scene_seeds(split, .)[j // episodes_per_scene]`, episode seed `scene_seed * 1000 + j %
episodes_per_scene`); shard s holds episodes [s E, (s + 1) E) with E = episodes_per_shard.
Everything is deterministic in the protocol.
"""

import json
import math
import multiprocessing
import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rsmp_jax import locks
from rsmp_jax.classes import NAMES, NUM_CLASSES
from rsmp_jax.data.shards import sha256, write_shard
from rsmp_jax.errors import UserError

SPLITS = ("train", "val", "test")
FORMAT = "rsmp-map-dataset/1"


def write_json(path, data) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def _sample_steps(protocol: dict, steps: int, cap: int) -> list:
    chosen = [steps - 1] if protocol["sampling"] == "end" else list(range(steps))
    return chosen[:cap]


def sim_plan(protocol: dict, split: str) -> list:
    """The split's shards as tasks: lists of {"id", "scene_seed", "episode_seed", "cap"}."""
    from rsmp_jax.sim.commands import episode_plan

    if protocol["sampling"] not in ("end", "step"):
        raise UserError(f"protocol {protocol['name']}: sampling must be 'end' or 'step', got {protocol['sampling']!r}")
    per_episode = 1 if protocol["sampling"] == "end" else protocol["sim"]["steps"]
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


def _worker_init() -> None:
    # One XLA thread per worker process: the workers are the parallelism.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")


class _Sources:
    """Episodes and scenes for one shard task, caching the last scene (episodes share scenes)."""

    def __init__(self, protocol: dict):
        self.protocol, self.scene = protocol, None

    def scene_for(self, seed: int):
        from rsmp_jax.sim.scene import generate_scene

        if self.scene is None or self.scene.seed != seed:
            self.scene = generate_scene(seed)
        return self.scene

    def episode(self, ref: dict):
        from rsmp_jax.sim.episode import simulate_episode

        if "file" in ref:
            from rsmp_jax.data.mcap_io import read_episode

            episode = read_episode(ref["file"])
            return episode, self.scene_for(episode.scene_seed), ref["file"]
        scene = self.scene_for(ref["scene_seed"])
        episode = simulate_episode(scene, ref["episode_seed"], sim_config(self.protocol["sim"]))
        return episode, scene, f"scene {ref['scene_seed']} episode {ref['episode_seed']}"


def sim_config(plain: dict):
    from rsmp_jax.sim.episode import SimConfig
    from rsmp_jax.sim.render import Camera

    plain = dict(plain)
    if "camera" in plain:
        plain["camera"] = Camera(**plain["camera"])
    return SimConfig(**plain)


def shard_samples(protocol: dict, task: list, sources: _Sources) -> dict:
    """Accumulate every episode of a task -> the shard's arrays (keys of shards.DTYPES)."""
    from rsmp_jax.mapping import MapConfig
    from rsmp_jax.mapping.episodes import accumulate, ground_truth, validate_episode

    config = MapConfig(**protocol["mapping"])
    parts = {k: [] for k in ("map", "labels", "observed", "episode", "step", "scene_seed")}
    for ref in task:
        episode, scene, where = sources.episode(ref)
        validate_episode(episode, where)
        cap = episode.steps if ref["cap"] is None else ref["cap"]
        steps = np.array(_sample_steps(protocol, episode.steps, cap))
        maps, observed = accumulate(episode, config, where)
        labels = ground_truth(scene.labels, scene.resolution, episode.poses[steps], config)
        parts["map"].append(maps[steps])
        parts["observed"].append(observed[steps])
        parts["labels"].append(labels)
        parts["episode"].append(np.full(len(steps), ref["id"]))
        parts["step"].append(steps)
        parts["scene_seed"].append(np.full(len(steps), episode.scene_seed))
    return {k: np.concatenate(v) for k, v in parts.items()}


def shard_record(path: Path, arrays: dict) -> dict:
    labels, observed = arrays["labels"].astype(np.int64), arrays["observed"]
    predicted = arrays["map"].argmax(-1)
    n = len(labels)
    present = np.zeros((n, NUM_CLASSES), bool)
    present[np.repeat(np.arange(n), labels[0].size), labels.reshape(-1)] = True
    return {"file": path.name, "num_maps": n, "sha256": sha256(path), "bytes": path.stat().st_size,
            "class_cells": np.bincount(labels.reshape(-1), minlength=NUM_CLASSES).tolist(),
            "class_maps": present.sum(0).tolist(),
            "observed_cells": int(observed.sum()),
            "observed_class_cells": np.bincount(labels[observed], minlength=NUM_CLASSES).tolist(),
            "observed_agreeing_cells": int((predicted == labels)[observed].sum()),
            "episodes": sorted(set(arrays["episode"].tolist())),
            "scene_seeds": sorted(set(arrays["scene_seed"].tolist()))}


def _build_shard(job) -> dict:
    protocol, split_dir, index, task = job
    path = Path(split_dir) / f"shard-{index:05d}.npz"
    arrays = shard_samples(protocol, task, _Sources(protocol))
    write_shard(path, arrays)
    record = shard_record(path, arrays)
    write_json(path.with_suffix(".json"), record)
    return record


def _done(split_dir: Path, index: int):
    """The shard's record if the shard is complete and intact, else None."""
    record_path = split_dir / f"shard-{index:05d}.json"
    shard_path = split_dir / f"shard-{index:05d}.npz"
    if not (record_path.is_file() and shard_path.is_file()):
        return None
    try:
        record = json.loads(record_path.read_text())
    except json.JSONDecodeError:
        return None
    return record if record.get("sha256") == sha256(shard_path) else None


def code_fingerprint() -> str:
    """A digest of the simulator's and the mapper's source: a resumed build never mixes shards made
    by two versions of the code that produces them."""
    import hashlib

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted([*(root / "sim").glob("*.py"), *(root / "mapping").glob("*.py")]):
        digest.update(path.name.encode() + path.read_bytes())
    return digest.hexdigest()[:16]


def build_dataset(protocol: dict, out, source: str = "sim", workers: int = 1) -> dict:
    """Build (or resume building) the dataset in `out`, holding its lock (rsmp_jax.locks) throughout."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with locks.hold(out, "dataset folder"):
        return _build(protocol, out, source, workers)


def _build(protocol: dict, out: Path, source: str, workers: int) -> dict:
    identity = {"format": FORMAT, "protocol": protocol, "source": source, "code": code_fingerprint()}
    started = out / "build.json"
    if started.is_file() and json.loads(started.read_text()) != identity:
        raise UserError(f"{out}: already holds a dataset built with another protocol, source or version of "
                        f"rsmp_jax/sim or rsmp_jax/mapping ({started}); choose a fresh --out")
    write_json(started, identity)
    plan = ({split: sim_plan(protocol, split) for split in SPLITS} if source == "sim"
            else mcap_plan(protocol, Path(source)))
    records, jobs = {split: {} for split in SPLITS}, []
    for split, tasks in plan.items():
        (out / split).mkdir(exist_ok=True)
        for index, task in enumerate(tasks):
            record = _done(out / split, index)
            if record is None:
                jobs.append((protocol, str(out / split), index, task))
            else:
                records[split][index] = record
    with tqdm(total=sum(len(t) for t in plan.values()), initial=sum(map(len, records.values())),
              desc=f"build-dataset {protocol['name']}", unit="shard") as bar:
        if workers > 1 and len(jobs) > 1:
            context = multiprocessing.get_context("spawn")  # jax does not survive fork
            with context.Pool(workers, initializer=_worker_init) as pool:
                for job, record in zip(jobs, pool.imap(_build_shard, jobs)):
                    records[Path(job[1]).name][job[2]] = record
                    bar.update()
        else:
            for job in jobs:
                records[Path(job[1]).name][job[2]] = _build_shard(job)
                bar.update()
    manifest = make_manifest(protocol, source, {s: [records[s][i] for i in range(len(plan[s]))] for s in SPLITS})
    manifest["code"] = identity["code"]
    from rsmp_jax.data.stats import write_reports

    write_reports(out, manifest)
    write_json(out / "manifest.json", manifest)
    return manifest


def make_manifest(protocol: dict, source: str, records: dict) -> dict:
    from rsmp_jax.mapping import MapConfig

    config = MapConfig(**protocol["mapping"])
    splits = {}
    for split, shards in records.items():
        total = {k: np.sum([r[k] for r in shards], axis=0).tolist() if shards else [0] * NUM_CLASSES
                 for k in ("class_cells", "class_maps", "observed_class_cells")}
        observed = sum(r["observed_cells"] for r in shards)
        agreeing = sum(r["observed_agreeing_cells"] for r in shards)
        splits[split] = {
            "num_maps": sum(r["num_maps"] for r in shards),
            "num_episodes": len({e for r in shards for e in r["episodes"]}),
            "scene_seeds": sorted({s for r in shards for s in r["scene_seeds"]}),
            "shards": [{k: r[k] for k in ("file", "num_maps", "sha256", "bytes")} for r in shards],
            "stats": {**total, "observed_cells": observed,
                      "observed_agreement": agreeing / observed if observed else None},
        }
    return {
        "format": FORMAT, "protocol": protocol, "source": source,
        "map_shape": [config.map_size, config.map_size, NUM_CLASSES], "classes": list(NAMES),
        "mapping": {f: getattr(config, f) for f in config.__dataclass_fields__},
        "storage": "per split, shards of compressed npz: map float16 probabilities, labels uint8, observed bool",
        "splits": splits,
    }
