"""Building a map dataset: episodes (simulated, or MCAP files) -> accumulated maps -> shards.

`build_dataset(protocol, out, source="sim", workers=1)`: protocol is plain data from
experiments/datasets.py; source "sim" simulates the episodes, or names a folder of MCAP episodes
(`<dir>/<split>/*.mcap`, `<dir>/<split>_*.mcap` as `rsmp simulate` names them, or any `*.mcap`
split by the scene seed it records) whose ground truth comes from regenerating each episode's
scene. A control protocol (rsmp_jax.data.control, the relational control benchmark) generates its
maps instead: source "control" in the records, the rule in the manifest ("rule"), its own code
fingerprint (CONTROL_CODE). Returns the manifest.

Layout of `out`:
  build.json                 the protocol, source and code fingerprint this folder is being built with
  <split>/shard-00000.npz    samples (rsmp_jax.data.shards), written atomically
  <split>/shard-00000.json   its record: samples, sha256, bytes, class statistics, the task it was made from
  manifest.json              written last: counts, seeds, config, storage, checksums, statistics
  stats.md, stats.png, preview.png   (rsmp_jax.data.stats)
Resumable: a shard counts as done when its record exists, its checksum matches and it was made
from the same task (the same episode seeds, or MCAP files with the same sha256), so a kill loses
at most the shards being written (one per worker), re-running the same command finishes the set,
and a --source folder whose files changed gets the shards they touch rebuilt (shards past the new
plan's end are deleted): the result equals a fresh build. A folder started with another protocol,
source or version of the code that makes samples (`SAMPLE_CODE`) is refused once it holds a shard
(a start that failed before its first shard binds nothing: the next build replaces build.json),
and so is a second build on a folder being built (its lock, `out/.lock`, names the holder). Taking
the lock deletes the temporaries of killed writers in the folder and its split folders.

Which episodes go into which shard: rsmp_jax.data.plan; how a shard's samples are made:
rsmp_jax.data.samples; shard records and the manifest: rsmp_jax.data.manifest.
Everything is deterministic in the protocol.
"""

import ast
import hashlib
import json
from pathlib import Path

from tqdm import tqdm

from rsmp_jax import locks
from rsmp_jax.data.control import control_plan, control_rule, control_shard
from rsmp_jax.data.control_protocols import is_control
from rsmp_jax.data.manifest import FORMAT, make_manifest, shard_record
from rsmp_jax.data.plan import SPLITS, mcap_plan, sim_plan
from rsmp_jax.data.samples import Sources, shard_samples
from rsmp_jax.data.shards import sha256, write_shard
from rsmp_jax.errors import UserError
from rsmp_jax.files import remove_stale_temporaries, write_json
from rsmp_jax.workers import worker_pool


def _shard_arrays(protocol: dict, task) -> dict:
    if is_control(protocol):
        return control_shard(protocol, task)
    return shard_samples(protocol, task, Sources(protocol))


def _build_shard(job) -> dict:
    protocol, split_dir, index, task = job
    path = Path(split_dir) / f"shard-{index:05d}.npz"
    arrays = _shard_arrays(protocol, task)
    write_shard(path, arrays)
    record = {**shard_record(path, arrays), "task": task}
    write_json(path.with_suffix(".json"), record)
    return record


def _done(split_dir: Path, index: int, task: list):
    """The shard's record if the shard is complete, intact and made from `task` (the same episodes:
    seeds, or MCAP files with the same sha256), else None."""
    record_path = split_dir / f"shard-{index:05d}.json"
    shard_path = split_dir / f"shard-{index:05d}.npz"
    if not (record_path.is_file() and shard_path.is_file()):
        return None
    try:
        record = json.loads(record_path.read_text())
    except json.JSONDecodeError:
        return None
    return record if record.get("task") == task and record.get("sha256") == sha256(shard_path) else None


def _remove_shards_from(split_dir: Path, first: int) -> None:
    """Delete the shards (and records) numbered `first` and up: left by a build of a larger --source."""
    for path in split_dir.glob("shard-*.*"):
        number = path.name[len("shard-"):].split(".")[0]
        if number.isdigit() and int(number) >= first:
            path.unlink()


def _read_identity(path: Path):
    """build.json's content, None if absent; UserError if it is not JSON."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: not valid JSON ({err}); not a folder rsmp build-dataset made? Choose a fresh "
                        "--out (or delete the folder to rebuild it)") from None


# The modules whose code decides a sample's arrays (scenes, episodes, maps, shard format); command,
# preview, statistics and report code is left out, so moving it never blocks resuming a build.
SAMPLE_CODE = ("classes.py", "frames.py",
               "sim/scene.py", "sim/canvas.py", "sim/furniture.py", "sim/layout.py", "sim/checks.py",
               "sim/generate.py", "sim/agent.py", "sim/render.py", "sim/episode.py", "sim/simulate.py", "sim/plan.py",
               "mapping/config.py", "mapping/projection.py", "mapping/pooling.py", "mapping/registration.py",
               "mapping/bayes.py", "mapping/accumulator.py", "mapping/ground_truth.py", "mapping/episodes.py",
               "data/mcap_io.py", "data/plan.py", "data/samples.py", "data/shards.py")
# the same for the control benchmark's maps (rsmp_jax.data.control)
CONTROL_CODE = ("classes.py", "mapping/config.py", "data/control.py", "data/shards.py")


def code_fingerprint(root=None, names=SAMPLE_CODE) -> str:
    """A digest of the code of `names` (SAMPLE_CODE, or CONTROL_CODE for a control protocol): a resumed
    build never mixes shards made by two versions of the code that produces them. It digests the
    syntax tree without docstrings, so comments, docstrings and formatting do not count."""
    root = Path(root) if root else Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for name in names:
        tree = ast.parse((root / name).read_text())
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                    and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
        digest.update(name.encode() + ast.dump(tree).encode())
    return digest.hexdigest()[:16]


def build_dataset(protocol: dict, out, source: str = "sim", workers: int = 1) -> dict:
    """Build (or resume building) the dataset in `out`, holding its lock (rsmp_jax.locks) throughout."""
    if is_control(protocol) and source != "sim":
        raise UserError(f"--source {source}: protocol {protocol['name']} generates its maps (a control protocol); "
                        "leave out --source")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with locks.hold(out, "dataset folder"):
        remove_stale_temporaries(out, recursive=True)
        return _build(protocol, out, source, workers)


def _build(protocol: dict, out: Path, source: str, workers: int) -> dict:
    control = is_control(protocol)
    source = "control" if control else source
    identity = {"format": FORMAT, "protocol": protocol, "source": source,
                "code": code_fingerprint(names=CONTROL_CODE if control else SAMPLE_CODE)}
    started = out / "build.json"
    if (out / "config.json").is_file() and not started.is_file():
        raise UserError(f"--out {out}: is a run directory (it holds config.json); choose a dataset folder")
    existing = _read_identity(started)
    if existing is not None and existing != identity and list(out.glob("*/shard-*.json")):
        raise UserError(f"{out}: already holds a dataset built with another protocol, source or version of "
                        f"the sample code ({started}); choose a fresh --out")
    if control:
        plan = control_plan(protocol)
    elif source == "sim":
        plan = {split: sim_plan(protocol, split) for split in SPLITS}
    else:
        plan = mcap_plan(protocol, Path(source))
    write_json(started, identity)
    records, jobs = {split: {} for split in SPLITS}, []
    for split, tasks in plan.items():
        (out / split).mkdir(exist_ok=True)
        _remove_shards_from(out / split, len(tasks))
        for index, task in enumerate(tasks):
            record = _done(out / split, index, task)
            if record is None:
                jobs.append((protocol, str(out / split), index, task))
            else:
                records[split][index] = record
    with tqdm(total=sum(len(t) for t in plan.values()), initial=sum(map(len, records.values())),
              desc=f"build-dataset {protocol['name']}", unit="shard") as bar:
        if workers > 1 and len(jobs) > 1:
            with worker_pool(workers) as pool:
                for job, record in zip(jobs, pool.imap(_build_shard, jobs)):
                    records[Path(job[1]).name][job[2]] = record
                    bar.update()
        else:
            for job in jobs:
                records[Path(job[1]).name][job[2]] = _build_shard(job)
                bar.update()
    manifest = make_manifest(protocol, source, {s: [records[s][i] for i in range(len(plan[s]))] for s in SPLITS})
    manifest["code"] = identity["code"]
    if control:
        manifest["rule"] = control_rule(protocol)
    from rsmp_jax.data.stats import write_reports

    write_reports(out, manifest)
    write_json(out / "manifest.json", manifest)
    return manifest
