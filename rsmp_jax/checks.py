"""Checks of user input before it is used: arrays (shape, dtype, finiteness, range) and the memory
that a count, size or batch option implies.

    check_array(a, "maps.npz: 'map'", ndim=4, kind="f", low=0.0, high=1.0)   # UserError naming the problem
    check_probabilities(maps, "maps.npz: 'map'")                           # >= 0, each cell sums to 1
    check_memory(nbytes, "--size 100000")                                 # UserError when it cannot fit
    check_input_file(path, "an .mcap recording")                          # a folder or nothing is one line

`where` names the file and array (or the option) in the message. Memory is compared with what the
machine has free now (/proc/meminfo MemAvailable, else the physical memory; an accelerator's own
memory for what lives there: `on_device=True`), so a command that
could never fit stops in one line before it allocates anything, instead of dying of a
MemoryError (or the kernel's OOM killer) later.
"""

import os

import numpy as np

from rsmp_jax.errors import UserError

KINDS = {"f": "floating-point", "i": "integer", "u": "unsigned integer", "b": "boolean"}
SUM_TOLERANCE = 0.02  # a probability map's cell sums: float16 storage rounds each of 27 entries by <= 2^-11


def check_array(array, where: str, *, ndim=None, shape=None, kind=None, finite: bool = True, low=None,
                high=None) -> np.ndarray:
    """`array` as an ndarray, after checking it: `ndim`, `shape` (None entries match any size),
    `kind` (numpy dtype kinds it may have, e.g. "f", "iu", "iub"), finiteness (floats) and the
    closed range [low, high]. -> the array (unchanged)."""
    array = np.asarray(array)
    if kind is not None and array.dtype.kind not in kind:
        wanted = " or ".join(KINDS.get(k, k) for k in kind)
        raise UserError(f"{where}: dtype {array.dtype}, expected {wanted} values")
    if ndim is not None and array.ndim != ndim:
        raise UserError(f"{where}: shape {array.shape} has {array.ndim} dimensions, expected {ndim}")
    if shape is not None and (len(shape) != array.ndim or any(w is not None and w != n for w, n in zip(shape, array.shape))):
        wanted = "(" + ", ".join("any" if w is None else str(w) for w in shape) + ")"
        raise UserError(f"{where}: shape {array.shape}, expected {wanted}")
    if not array.size:
        return array
    if finite and array.dtype.kind == "f" and not np.isfinite(array).all():
        bad = array[~np.isfinite(array)]
        raise UserError(f"{where}: holds {bad.size} non-finite values (e.g. {bad.flat[0]})")
    if low is not None and array.min() < low:
        raise UserError(f"{where}: holds values below {low} (min {array.min()})")
    if high is not None and array.max() > high:
        raise UserError(f"{where}: holds values above {high} (max {array.max()})")
    return array


def check_probabilities(maps, where: str, tolerance: float = SUM_TOLERANCE) -> np.ndarray:
    """(..., C) class distributions: finite, in [0, 1], each cell's sum 1 within `tolerance`."""
    maps = check_array(maps, where, kind="f", low=0.0, high=1.0 + tolerance)
    if maps.size:
        sums = maps.astype(np.float32).sum(axis=-1)
        off = np.abs(sums - 1.0)
        if off.max() > tolerance:
            cell = np.unravel_index(off.argmax(), sums.shape)
            raise UserError(f"{where}: not class probabilities: cell {tuple(int(i) for i in cell)} sums to "
                            f"{sums[cell]:.4g}, not 1 (each cell holds one distribution over the "
                            f"{maps.shape[-1]} classes)")
    return maps


def check_input_file(path, expected: str) -> None:
    """UserError unless `path` is an existing file (not a folder); `expected` says what to give instead."""
    if os.path.isdir(path):
        raise UserError(f"{path}: is a folder; give {expected}")
    if not os.path.isfile(path):
        raise UserError(f"{path}: no such file (expected {expected})")


def available_memory() -> int:
    """Bytes of memory free for a new allocation now (MemAvailable), else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def device_memory():
    """Bytes free on JAX's first accelerator (its memory_stats), None on a CPU (host memory is the limit)."""
    import jax

    device = jax.local_devices()[0]
    stats = device.memory_stats() if device.platform != "cpu" else None
    if not stats or "bytes_limit" not in stats:
        return None
    return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))


def gib(nbytes: float) -> str:
    return f"{nbytes / 2 ** 30:.1f} GiB"


def check_memory(nbytes: float, what: str, hint: str = "lower it", on_device: bool = False) -> None:
    """UserError when `nbytes` (what `what`, an option or a config key with its value, needs) exceed
    the memory available: the host's, or with on_device=True the accelerator's when there is one."""
    free = (device_memory() if on_device else None) or available_memory()
    if nbytes > free:
        raise UserError(f"{what}: needs about {gib(nbytes)} of memory, more than the {gib(free)} available; {hint}")
