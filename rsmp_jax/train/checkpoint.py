"""Checkpoints: a pytree of arrays as one .npz with named keys, a JSON header and a checksum.

    save_checkpoint(path, tree, meta)        # atomic and fsynced (rsmp_jax.files)
    tree, meta = load_checkpoint(path, like)  # `like`: a pytree of the expected structure and shapes

Leaves are stored under their key paths ("params/encoder/conv1/w", "opt/mu/..."), so a checkpoint
reads like the model and can be opened with plain numpy (`np.load(path, allow_pickle=False)`).
The member "__header__" holds UTF-8 JSON {"meta": ..., "sha256": ...}; the digest covers every
array's name, dtype, shape and bytes and the meta, so a truncated or corrupted file is reported as
such (UserError) and never loaded. A checkpoint whose names, shapes or dtypes differ from `like`
(another model or width) is refused the same way.
"""

import hashlib
import json
from pathlib import Path

import jax
import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_npz

HEADER = "__header__"


def named_leaves(tree) -> dict:
    """pytree -> {"a/b/c": leaf} in leaf order, names from the key paths (dict keys, NamedTuple fields)."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(path, simple=True, separator="/"): leaf for path, leaf in leaves}


def _digest(arrays: dict, meta: dict) -> str:
    h = hashlib.sha256(json.dumps(meta, sort_keys=True).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(path, tree, meta: dict) -> None:
    path = Path(path)
    arrays = {name: np.asarray(leaf) for name, leaf in named_leaves(tree).items()}
    if HEADER in arrays:
        raise ValueError(f"a leaf is named {HEADER!r}, which the checkpoint format reserves")
    header = json.dumps({"meta": meta, "sha256": _digest(arrays, meta)}).encode()
    write_npz(path, {**arrays, HEADER: np.frombuffer(header, np.uint8)}, fsync=True)


def _read(path) -> tuple:
    """-> (arrays, meta), checksum verified; UserError if the file is unreadable or corrupted."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        header = json.loads(arrays.pop(HEADER).tobytes().decode())
        meta, digest = header["meta"], header["sha256"]
    except FileNotFoundError:
        raise UserError(f"{path}: no such checkpoint") from None
    except Exception as err:  # zipfile and numpy raise many types for bad bytes (tokenize.TokenError too)
        raise UserError(f"{path}: truncated or corrupted checkpoint ({type(err).__name__}); not loaded") from None
    if _digest(arrays, meta) != digest:
        raise UserError(f"{path}: checksum mismatch, the checkpoint is corrupted; not loaded")
    return arrays, meta


def read_meta(path) -> dict:
    """The meta dict of a verified checkpoint."""
    return _read(path)[1]


def load_checkpoint(path, like) -> tuple:
    """-> (tree with the structure of `like`, meta). Names, shapes and dtypes must match `like`,
    whose leaves may be arrays or jax.ShapeDtypeStruct (from jax.eval_shape)."""
    arrays, meta = _read(path)
    expected = named_leaves(like)
    missing, unexpected = sorted(set(expected) - set(arrays)), sorted(set(arrays) - set(expected))
    if missing or unexpected:
        raise UserError(f"{path}: checkpoint of a different model (missing {missing[:3]}, "
                        f"unexpected {unexpected[:3]}{' ...' if len(missing) + len(unexpected) > 6 else ''})")
    for name, want in expected.items():
        got = arrays[name]
        if got.shape != tuple(want.shape) or got.dtype != np.dtype(want.dtype):
            raise UserError(f"{path}: checkpoint of a different model ({name} is {got.dtype}{list(got.shape)}, "
                            f"expected {np.dtype(want.dtype)}{list(want.shape)})")
    treedef = jax.tree_util.tree_structure(like)
    return jax.tree_util.tree_unflatten(treedef, [arrays[name] for name in expected]), meta
