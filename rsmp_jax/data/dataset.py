"""The map dataset, read side: `open_split(root, split) -> MapSplit`, shuffled batches by seed.

`open_split(root, split)` reads `root/manifest.json` (written by `rsmp build-dataset`), checks
the format, the map shape (H, W, 27), that every shard of the split exists with its size and
sha256 and holds arrays of the manifest's shapes, and raises UserError naming the file otherwise
(for a folder with no manifest, with the command that builds it: `build_command(root)`).

`MapSplit`: `num_maps` int, `map_shape` (H, W, C), `manifest` dict (the whole manifest).
`MapSplit.batches(batch_size, seed, epoch, shuffle=True, drop_last=True)` yields dicts of
numpy arrays
    "map" (B, H, W, 27) float32  accumulated partial map, probabilities (each cell sums to 1)
    "labels" (B, H, W) int32      ground truth
    "observed" (B, H, W) bool     cells the input map has seen
deterministic in (seed, epoch). Shuffling is two-level so memory stays bounded on big splits:
shards are permuted, then read `buffer_shards` at a time and their samples permuted together;
a background thread reads the next group and another assembles batches (float16 -> float32,
renormalised) into a queue of `prefetch_batches`, so the consumer only waits when training is
faster than the loader. A split small enough (`cache_bytes`, as float16 in memory) is kept
decompressed after its first epoch.
Without shuffle, samples come in shard order, and `drop_last=False` yields a short last batch.
"""

import json
import queue
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.data.manifest import FORMAT
from rsmp_jax.data.shards import check_shard_header, read_shard, sha256
from rsmp_jax.errors import UserError


def build_command(root, path=None) -> str:
    """The `rsmp build-dataset` command that makes the dataset at `root`: with its protocol where the
    folder's name is one of the protocol file `path` (`control_protocols.folder_protocol`), else with a placeholder P."""
    from rsmp_jax.data.control_protocols import folder_protocol

    protocol = folder_protocol(root, path)
    protocols = "" if path is None else f" --protocols {path}"
    if protocol is None:
        return (f"`rsmp build-dataset --protocol P{protocols} --out {root}` "
                f"(P a protocol of {path or 'experiments/datasets.py'})")
    return f"`rsmp build-dataset --protocol {protocol}{protocols} --out {root} --workers 2`"


def open_split(root: str, split: str, verify: bool = True) -> "MapSplit":
    root = Path(root)
    path = root / "manifest.json"
    if not path.is_file():
        raise UserError(f"{root}: no finished dataset (no manifest.json); make it with {build_command(root)}")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UserError(f"{path}: corrupt manifest ({err})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise UserError(f"{path}: not a {FORMAT} manifest")
    shape = tuple(manifest.get("map_shape", ()))
    if len(shape) != 3 or shape[2] != NUM_CLASSES:
        raise UserError(f"{path}: map_shape {list(shape)}, expected (H, W, {NUM_CLASSES})")
    if split not in manifest.get("splits", {}):
        raise UserError(f"{path}: no split {split!r} (has {', '.join(manifest.get('splits', {}))})")
    shards = manifest["splits"][split]["shards"]
    for shard in shards:
        file = root / split / shard["file"]
        if not file.is_file():
            raise UserError(f"{file}: missing shard (listed in {path})")
        if file.stat().st_size != shard["bytes"] or (verify and sha256(file) != shard["sha256"]):
            raise UserError(f"{file}: checksum mismatch (corrupt or changed since {path} was written)")
        check_shard_header(file, shape, shard["num_maps"])
    return MapSplit(root, split, manifest)


class MapSplit:
    def __init__(self, root: Path, split: str, manifest: dict, buffer_shards: int = 4, cache_bytes: int = 4 << 30,
                 prefetch_batches: int = 16):
        self.manifest = manifest
        self.map_shape = tuple(manifest["map_shape"])
        self._files = [root / split / s["file"] for s in manifest["splits"][split]["shards"]]
        self._sizes = [s["num_maps"] for s in manifest["splits"][split]["shards"]]
        self.num_maps = sum(self._sizes)
        self._buffer = buffer_shards
        self._prefetch = prefetch_batches
        self._cache = {} if self.num_maps * np.prod(self.map_shape) * 2 <= cache_bytes else None
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return self.num_maps

    def _shard(self, index: int) -> dict:
        if self._cache is not None and index in self._cache:
            return self._cache[index]
        arrays = read_shard(self._files[index], self.map_shape)
        if len(arrays["map"]) != self._sizes[index]:
            raise UserError(f"{self._files[index]}: {len(arrays['map'])} maps, the manifest says {self._sizes[index]}")
        arrays = {k: arrays[k] for k in ("map", "labels", "observed")}
        if self._cache is not None:
            with self._lock:
                self._cache[index] = arrays
        return arrays

    def _group(self, shards: list, rng) -> dict:
        parts = [self._shard(i) for i in shards]
        group = {k: np.concatenate([p[k] for p in parts]) if len(parts) > 1 else parts[0][k] for k in parts[0]}
        order = rng.permutation(len(group["map"])) if rng is not None else np.arange(len(group["map"]))
        return group, order

    def batches(self, batch_size: int, seed: int, epoch: int, shuffle: bool = True, drop_last: bool = True):
        if batch_size < 1:
            raise UserError(f"batch_size must be >= 1, got {batch_size}")
        ready = queue.Queue(maxsize=self._prefetch)
        stop = threading.Event()

        def offer(item) -> bool:
            while not stop.is_set():
                try:
                    ready.put(item, timeout=0.1)
                    return True
                except queue.Full:
                    continue
            return False

        def produce():
            try:
                for batch in self._batches(batch_size, seed, epoch, shuffle, drop_last):
                    if not offer(batch):
                        return
                offer(_END)
            except BaseException as err:  # handed to the consumer, raised there
                offer(_Failure(err))

        threading.Thread(target=produce, daemon=True).start()
        try:
            while (item := ready.get()) is not _END:
                if isinstance(item, _Failure):
                    raise item.error
                yield item
        finally:
            stop.set()  # the consumer stopped early: let the producer finish

    def _batches(self, batch_size, seed, epoch, shuffle, drop_last):
        """The batches in order, synchronously; the next shard group is read while one is served."""
        rng = np.random.default_rng([int(seed), int(epoch)]) if shuffle else None
        shard_order = rng.permutation(len(self._files)) if shuffle else np.arange(len(self._files))
        groups = [shard_order[i:i + self._buffer].tolist() for i in range(0, len(shard_order), self._buffer)]
        group_rngs = [np.random.default_rng([int(seed), int(epoch), g]) if shuffle else None for g in range(len(groups))]
        pending = []  # (group arrays, index) not yet served, less than one batch
        with ThreadPoolExecutor(1) as prefetch:
            future = prefetch.submit(self._group, groups[0], group_rngs[0]) if groups else None
            for g in range(len(groups)):
                group, order = future.result()
                if g + 1 < len(groups):
                    future = prefetch.submit(self._group, groups[g + 1], group_rngs[g + 1])
                pending.extend((group, i) for i in order)
                for start in range(0, len(pending) - batch_size + 1, batch_size):
                    yield _collate(pending[start:start + batch_size])
                pending = pending[len(pending) - len(pending) % batch_size:]
        if pending and not drop_last:
            yield _collate(pending)


class _Failure:
    def __init__(self, error: BaseException):
        self.error = error


_END = object()


def _collate(items: list) -> dict:
    groups = {}
    for group, i in items:  # usually one group: gather each group's rows at once
        groups.setdefault(id(group), (group, []))[1].append(i)
    parts = [(g, np.array(rows)) for g, rows in groups.values()]
    pick = lambda key: np.concatenate([g[key][rows] for g, rows in parts]) if len(parts) > 1 else parts[0][0][key][parts[0][1]]
    maps = pick("map").astype(np.float32)
    maps /= (maps @ np.ones(maps.shape[-1], np.float32))[..., None]  # float16 storage rounds each cell's sum by ~1e-3
    return {"map": maps, "labels": pick("labels").astype(np.int32), "observed": pick("observed")}
