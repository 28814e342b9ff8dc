"""Map-dataset shards: one compressed .npz per group of episodes, written atomically.

A shard holds N samples (N may differ between shards):
| key | shape, dtype | meaning |
|---|---|---|
| map | (N, H, W, C) float16 | accumulated partial map, class probabilities (rounded to float16) |
| labels | (N, H, W) uint8 | ground-truth classes, egocentric crop of the scene map |
| observed | (N, H, W) bool | cells observed by the episode up to this step |
| episode | (N,) int32 | episode index within the split |
| step | (N,) int16 | step of the episode the sample was taken after |
| scene_seed | (N,) int64 | the scene (regenerate with rsmp_jax.sim.scene.generate_scene) |

Storage: float16 + zip deflate (np.savez_compressed). Unobserved cells are exactly uniform and
compress to almost nothing, so a shard costs roughly the observed fraction of its raw float16
size. `write_shard` writes atomically (rsmp_jax.files): a kill leaves
either the old state or the whole shard. `read_shard` checks keys, shapes and dtypes and raises
UserError naming the file; `check_shard_header` checks the same from the .npy headers only (cheap,
for `open_split`). `sha256(path)` is the manifest's checksum.
"""

import hashlib
import zipfile
from pathlib import Path

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_npz

DTYPES = {"map": np.float16, "labels": np.uint8, "observed": np.bool_, "episode": np.int32, "step": np.int16,
          "scene_seed": np.int64}


def write_shard(path, arrays: dict) -> None:
    path = Path(path)
    if set(arrays) != set(DTYPES):
        raise ValueError(f"shard keys {sorted(arrays)} != {sorted(DTYPES)}")
    write_npz(path, {k: np.asarray(v, DTYPES[k]) for k, v in arrays.items()}, compressed=True)


def _check_layout(path, found: dict, n: int, map_shape: tuple) -> None:
    """found: key -> (shape, dtype) of a shard's arrays; UserError unless they are the layout above."""
    if set(found) != set(DTYPES):
        raise UserError(f"{path}: shard has keys {sorted(found)}, expected {sorted(DTYPES)}")
    expected = {"map": (n, *map_shape), "labels": (n, *map_shape[:2]), "observed": (n, *map_shape[:2]),
                "episode": (n,), "step": (n,), "scene_seed": (n,)}
    for key, want in expected.items():
        shape, dtype = found[key]
        if tuple(shape) != want or np.dtype(dtype) != np.dtype(DTYPES[key]):
            raise UserError(f"{path}: {key} is {np.dtype(dtype)}{list(shape)}, "
                            f"expected {np.dtype(DTYPES[key])}{list(want)}")


def check_shard_header(path, map_shape: tuple, num_maps: int) -> None:
    """Check keys, shapes and dtypes from the .npy headers alone (nothing is decompressed but them)."""
    try:
        with zipfile.ZipFile(path) as archive:
            headers = {}
            for name in archive.namelist():
                with archive.open(name) as member:
                    version = np.lib.format.read_magic(member)
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read_header(member)
                headers[name.removesuffix(".npy")] = (shape, dtype)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise UserError(f"{path}: unreadable shard ({err})") from None
    _check_layout(path, headers, num_maps, map_shape)


def read_shard(path, map_shape: tuple) -> dict:
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise UserError(f"{path}: unreadable shard ({err})") from None
    n = len(arrays["map"]) if "map" in arrays else 0
    _check_layout(path, {k: (v.shape, v.dtype) for k, v in arrays.items()}, n, map_shape)
    if n and arrays["labels"].max() >= map_shape[2]:
        raise UserError(f"{path}: labels up to {arrays['labels'].max()}, outside 0..{map_shape[2] - 1}")
    return arrays


def sha256(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
