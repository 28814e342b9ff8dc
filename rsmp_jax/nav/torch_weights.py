"""Read a PyTorch state dict saved in torch's legacy serialization, without torch.

A legacy `.pth` file is five things back to back: a pickled magic number, a pickled protocol
version (1001), a pickled dict of system information, the pickled state dict itself (tensors
refer to storages by persistent id), a pickled list of storage keys, and then for each key the
storage's raw bytes (an int64 element count followed by the little-endian elements).

`read_state_dict(path)` returns {name: numpy array} (float32 / int64, C-contiguous copies).
The unpickler is restricted: `find_class` resolves only the names in `ALLOWED_GLOBALS` (the
OrderedDict container, torch's `_rebuild_tensor_v2` and the storage type names), each mapped to
a numpy-side stand-in; any other global raises `UserError`, so a crafted file cannot run code.
Anything else wrong with the file (missing, truncated, zip-format, not a state dict) is also a
one-line `UserError` naming the file.
"""

import collections
import io
import os
import pickle
import struct
from typing import NamedTuple

import numpy as np

from rsmp_jax.errors import UserError

LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
LEGACY_PROTOCOL = 1001

STORAGE_DTYPES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "ByteStorage": np.uint8,
    "BoolStorage": np.bool_,
}


class StorageType(NamedTuple):
    dtype: type


class StorageRef(NamedTuple):
    key: str
    dtype: type
    numel: int


class TensorRef(NamedTuple):
    storage: StorageRef
    offset: int
    size: tuple
    stride: tuple


def _rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad=False, backward_hooks=None, *rest):
    del requires_grad, backward_hooks, rest
    return TensorRef(storage, int(storage_offset), tuple(size), tuple(stride))


ALLOWED_GLOBALS = {
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor_v2,
    **{("torch", name): StorageType(dtype) for name, dtype in STORAGE_DTYPES.items()},
}


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler resolving only `ALLOWED_GLOBALS`; storages become `StorageRef` placeholders."""

    def __init__(self, file, source: str):
        super().__init__(file)
        self.source = source

    def find_class(self, module, name):
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise UserError(f"{self.source}: refusing to unpickle {module}.{name} (not a torch tensor type)") from None

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) >= 5 and pid[0] == "storage" and isinstance(pid[1], StorageType)):
            raise UserError(f"{self.source}: unexpected persistent id {pid!r:.80}")
        return StorageRef(str(pid[2]), pid[1].dtype, int(pid[4]))


def _materialise(ref: TensorRef, buffers: dict, source: str) -> np.ndarray:
    flat = buffers[ref.storage.key]
    if not ref.size:
        return flat[ref.offset].copy()
    last = ref.offset + sum((n - 1) * s for n, s in zip(ref.size, ref.stride))
    if last >= flat.size or ref.offset < 0 or min(ref.stride) < 0:
        raise UserError(f"{source}: tensor view outside its storage")
    itemsize = flat.itemsize
    view = np.lib.stride_tricks.as_strided(
        flat[ref.offset:], shape=ref.size, strides=[s * itemsize for s in ref.stride], writeable=False)
    return np.ascontiguousarray(view)


def read_state_dict(path: str) -> dict:
    """Legacy torch `.pth` at `path` -> {parameter name: numpy array}."""
    if not os.path.isfile(path):
        raise UserError(f"{path}: weights file not found")
    with open(path, "rb") as f:
        data = f.read()
    if data[:2] == b"PK":
        raise UserError(f"{path}: zip-format torch checkpoint; expected the legacy serialization")
    f = io.BytesIO(data)
    try:
        magic = RestrictedUnpickler(f, path).load()
        protocol = RestrictedUnpickler(f, path).load()
        sys_info = RestrictedUnpickler(f, path).load()
        if magic != LEGACY_MAGIC or protocol != LEGACY_PROTOCOL:
            raise UserError(f"{path}: not a legacy torch checkpoint (magic {magic!r:.40}, protocol {protocol!r:.20})")
        if not (isinstance(sys_info, dict) and sys_info.get("little_endian", False)):
            raise UserError(f"{path}: only little-endian checkpoints are supported")
        state = RestrictedUnpickler(f, path).load()
        keys = RestrictedUnpickler(f, path).load()
    except UserError:
        raise
    except Exception as err:  # truncated or garbled pickle stream
        raise UserError(f"{path}: corrupt torch checkpoint ({type(err).__name__}: {err})"[:300]) from None
    if not isinstance(state, dict) or not all(isinstance(v, TensorRef) for v in state.values()):
        raise UserError(f"{path}: not a state dict of tensors")
    storages = {v.storage.key: v.storage for v in state.values()}
    buffers = {}
    for key in keys:
        if key not in storages:
            raise UserError(f"{path}: storage {key} is listed but no tensor uses it")
        ref = storages[key]
        header = f.read(8)
        if len(header) < 8:
            raise UserError(f"{path}: truncated (storage {key} missing)")
        (numel,) = struct.unpack("<q", header)
        nbytes = numel * np.dtype(ref.dtype).itemsize
        raw = f.read(nbytes)
        if numel != ref.numel or len(raw) != nbytes:
            raise UserError(f"{path}: truncated or corrupt storage {key}")
        buffers[key] = np.frombuffer(raw, dtype=np.dtype(ref.dtype).newbyteorder("<"))
    missing = set(storages) - set(buffers)
    if missing:
        raise UserError(f"{path}: storages without data: {sorted(missing)[:3]}")
    return {name: _materialise(ref, buffers, path) for name, ref in state.items()}
