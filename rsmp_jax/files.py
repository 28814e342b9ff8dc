"""Atomic writes of every file the package produces: text, JSON, npz, PNG and matplotlib figures.

Each writer puts its bytes under a temporary name in the target's own folder
(`.NAME.tmpPID`, hidden and named by the writing process) and moves it into place with
os.replace, so a kill leaves either the old file or the new one, never half of either; on any
error the temporary is removed. Paths are `str` or `pathlib.Path`; the parent folder must exist
unless a writer says otherwise. `check_writable` tests a destination before long work starts. A
kill -9 can still leave a temporary behind: `remove_stale_temporaries(folder)` deletes those whose
writing process is gone.
"""

import contextlib
import json
import os
import tempfile
from pathlib import Path

from rsmp_jax.errors import UserError


@contextlib.contextmanager
def atomic_path(path, fsync: bool = False):
    """Yield a temporary path beside `path` (its folder made if missing); on a clean exit it replaces
    `path`.

    With fsync=True the temporary's contents are flushed to disk before the rename (checkpoints).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        yield tmp
        if fsync:
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _temporary_pid(name: str):
    """The writer's pid of a `.NAME.tmpPID` temporary, else None."""
    stem, _, pid = name.rpartition(".tmp")
    return int(pid) if name.startswith(".") and stem and pid.isdigit() else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale_temporaries(folder) -> list:
    """Delete the atomic writers' temporaries in `folder` whose process no longer runs; -> their names."""
    stale = [p for p in sorted(Path(folder).glob(".*.tmp*"))
             if (pid := _temporary_pid(p.name)) is not None and pid != os.getpid() and not _alive(pid)]
    for path in stale:
        path.unlink(missing_ok=True)
    return [p.name for p in stale]


def write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_bytes(path, data: bytes, fsync: bool = False) -> None:
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)


def write_json(path, data, indent: int = 1, sort_keys: bool = False) -> None:
    """JSON with a trailing newline."""
    write_text(path, json.dumps(data, indent=indent, sort_keys=sort_keys) + "\n")


def write_npz(path, arrays: dict, compressed: bool = False, fsync: bool = False) -> None:
    """numpy .npz of `arrays` (name -> array); read back with np.load(path, allow_pickle=False)."""
    import numpy as np

    save = np.savez_compressed if compressed else np.savez
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, "wb") as f:  # a file object: numpy would append ".npz" to a bare name
            save(f, **arrays)


def write_image(path, rgb) -> None:
    """An (H, W, 3) uint8 RGB image (or (H, W) grey) as PNG, through OpenCV."""
    import cv2
    import numpy as np

    image = np.asarray(rgb)
    ok, encoded = cv2.imencode(".png", image[:, :, ::-1] if image.ndim == 3 else image)
    if not ok:
        raise ValueError(f"{path}: OpenCV could not encode an image of shape {image.shape}")
    write_bytes(path, encoded.tobytes())


def save_figure(fig, path, **savefig_kwargs) -> None:
    """A matplotlib figure, in the format of `path`'s suffix (png by default)."""
    path = Path(path)
    savefig_kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **savefig_kwargs)


def check_writable(path, what: str, folder: bool) -> None:
    """Raise UserError unless `path` (a folder, or a file's folder) can be created or written.

    `what` names the option in the message (e.g. "--out"). Call it before long work, so nothing
    computes for minutes and then fails on its first write.
    """
    target = os.path.abspath(path)
    if folder and os.path.exists(target) and not os.path.isdir(target):
        raise UserError(f"{what} {path}: exists and is not a folder")
    if not folder and os.path.isdir(target):
        raise UserError(f"{what} {path}: is a folder")
    probe = target if folder else os.path.dirname(target)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    try:  # the only honest test (permissions, read-only mounts, root): create and drop a file
        if not os.path.isdir(probe):
            raise NotADirectoryError(probe)
        tempfile.TemporaryFile(dir=probe).close()
    except OSError:
        raise UserError(f"{what} {path}: not writable ({probe} does not accept new files)") from None


def make_folder(path, what: str = "--out") -> None:
    """os.makedirs(path, exist_ok=True), failures as one-line UserErrors."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise UserError(f"{what} {path}: cannot create the folder ({err.strerror})") from None
