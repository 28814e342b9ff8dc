"""Atomic writes of every file the package produces: text, JSON, npz, PNG and matplotlib figures.

Each writer puts its bytes under a temporary name in the target's own folder
(`.NAME.tmpPID`, hidden and named by the writing process) and moves it into place with
os.replace, so a kill leaves either the old file or the new one, never half of either; on any
error the temporary is removed. Paths are `str` or `pathlib.Path`; a missing parent folder is
made. `check_writable` tests a destination before long work starts (and refuses one that is an
input of the command). A failed write is one line naming the file (`write_error`): a read-only
folder, a folder in the way or a parent that is a file is a UserError (exit 2); a full disk,
a quota or the process's file-size limit (`ulimit -f`, EFBIG) an `OutOfSpace` (exit 1: free
space and run the same command again, it resumes). A kill -9 can still leave a temporary behind:
`remove_stale_temporaries(folder)` deletes those whose writing process is gone.
"""

import contextlib
import errno
import json
import os
import tempfile
from pathlib import Path

from rsmp_jax.errors import OutOfSpace, UserError

# errno -> what a failed write of a file means to its user
_NO_SPACE = {errno.ENOSPC: ("the disk is full", "free some space"),
             errno.EDQUOT: ("the disk quota is used up", "free some space"),
             errno.EFBIG: ("larger than this process's file-size limit", "raise the limit (ulimit -f)")}
_REFUSED = {errno.EACCES: "not writable (permission denied)", errno.EPERM: "not writable (operation not permitted)",
            errno.EROFS: "not writable (a read-only file system)", errno.EISDIR: "a folder is in the way",
            errno.ENOTDIR: "a parent of it is a file, not a folder", errno.ENOENT: "its folder is gone",
            errno.ENAMETOOLONG: "the name is too long"}


def write_error(err: OSError, path) -> UserError:
    """The one-line error of a failed write of `path` (OSError `err`): OutOfSpace for a full disk,
    quota or file-size limit, else a UserError; `err` itself when it is not about writing."""
    if err.errno in _NO_SPACE:
        what, remedy = _NO_SPACE[err.errno]
        return OutOfSpace(f"{path}: cannot write it, {what}; {remedy} and run the same command again (it resumes; "
                          "nothing half-written is used)")
    if err.errno in _REFUSED:
        return UserError(f"{path}: cannot write it, {_REFUSED[err.errno]}; choose another output")
    return err


@contextlib.contextmanager
def writing(path):
    """OSErrors of writing `path` inside the block (those naming `path`, or no file, as a write to an
    open stream does) -> write_error's one line: for appends that cannot go through atomic_path (a
    training log)."""
    try:
        yield
    except OSError as err:
        if err.filename not in (None, str(path)):
            raise
        raise write_error(err, path) from None


@contextlib.contextmanager
def atomic_path(path, fsync: bool = False):
    """Yield a temporary path beside `path` (its folder made if missing); on a clean exit it replaces
    `path`.

    With fsync=True the temporary's contents are flushed to disk before the rename (checkpoints).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        if fsync:
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        if err.filename not in (None, str(tmp)) and not str(path).startswith(str(err.filename)):
            raise  # not about this file or its folders (an input read inside the block)
        raise write_error(err, path) from None
    finally:
        with contextlib.suppress(OSError):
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


def remove_stale_temporaries(folder, recursive: bool = False) -> list:
    """Delete the atomic writers' temporaries in `folder` (and its subfolders, recursive=True) whose
    process no longer runs; -> their names."""
    found = Path(folder).rglob(".*.tmp*") if recursive else Path(folder).glob(".*.tmp*")
    stale = [p for p in sorted(found)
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


def check_writable(path, what: str, folder: bool, inputs=()) -> None:
    """Raise UserError unless `path` (a folder, or a file's folder) can be created or written, and
    is none of the command's `inputs` (files or folders it reads: an output there would overwrite one).

    `what` names the option in the message (e.g. "--out"). Call it before long work, so nothing
    computes for minutes and then fails on its first write.
    """
    target = os.path.abspath(path)
    for source in inputs:
        if source is not None and _same_file(target, source):
            raise UserError(f"{what} {path}: is the input {source}; writing it would overwrite the input, choose "
                            "another output")
    if folder and os.path.exists(target) and not os.path.isdir(target):
        raise UserError(f"{what} {path}: exists and is not a folder")
    if not folder and os.path.isdir(target):
        raise UserError(f"{what} {path}: is a folder")
    probe = target if folder else os.path.dirname(target)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise UserError(f"{what} {path}: {probe} is a file, not a folder")
    try:  # the only honest test (permissions, read-only mounts, root): create and drop a file
        tempfile.TemporaryFile(dir=probe).close()
    except OSError:
        raise UserError(f"{what} {path}: not writable ({probe} does not accept new files)") from None


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return os.path.realpath(a) == os.path.realpath(b)


def make_folder(path, what: str = "--out") -> None:
    """os.makedirs(path, exist_ok=True), failures as one-line UserErrors."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise UserError(f"{what} {path}: cannot create the folder ({err.strerror})") from None
