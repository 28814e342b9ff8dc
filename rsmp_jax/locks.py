"""Advisory folder locks: one process at a time writes a run directory or a dataset folder.

    with hold(folder, "run directory"):   # UserError naming the holder if another process has it
        ...

The lock is the file `folder/.lock`, locked with flock(2) and holding one JSON line {"pid",
"host", "command", "since"} of its holder. flock locks die with their process, so a lock file
left by a killed process (stale) is simply taken over, whatever pid it names; a live holder is
named in the error: "<folder>: in use by process PID on HOST (`COMMAND`, since TIME)". The file
is removed on release. Advisory: only code that takes the lock is kept out.
"""

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

from rsmp_jax.errors import UserError

LOCK = ".lock"


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info["since"]))
        return f"process {info['pid']} on {info['host']} (`{info['command']}`, since {since})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (its lock file is being written)"


def _acquire(path: Path, what: str) -> int:
    """An fd of `path` holding its flock, whose inode is still the one at `path` (a releasing
    holder unlinks the file, so a lock taken on the unlinked inode is retried)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UserError(f"{path.parent}: {what} in use by {_holder(path)}; wait for it to finish "
                            f"or stop it (lock file {path})") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def holder(folder) -> dict | None:
    """The lock file's {"pid", "host", "command", "since"} when its process seems to hold `folder`
    (alive on this host, or the file names another host), else None. Reads the file only, never
    takes the lock, so it cannot get in the way of a process starting; a stale file of a killed
    process reads None (unless its pid has been reused)."""
    try:
        info = json.loads((Path(folder) / LOCK).read_text())
        pid, host = int(info["pid"]), info["host"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if host == socket.gethostname():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass  # alive, another user's
    return info


@contextlib.contextmanager
def hold(folder, what: str = "folder"):
    """Hold `folder`'s lock (the folder must exist) for the `with` block."""
    path = Path(folder) / LOCK
    fd = _acquire(path, what)
    try:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv)[:200],
                "since": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        os.close(fd)
