"""One run per folder: an advisory ``flock`` on ``<run_dir>/.run.lock``, holding the owner's pid and host.

The kernel drops the lock when its process ends, however it ends (SIGKILL included), so a killed run never
leaves a stale lock that blocks ``resume=true``; the file's text only names the owner for the error message.
Locks are per process and re-entrant: a process that already holds a folder (a test calling stages in turn, a
resumed stage in the same interpreter) takes it again at no cost; ``release_run_locks`` lets them all go.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path
from typing import IO

__all__ = ["RunFolderLocked", "LOCK_NAME", "lock_run_folder", "release_run_locks"]

LOCK_NAME = ".run.lock"
_held: dict[Path, IO[str]] = {}


class RunFolderLocked(RuntimeError):
    """Another live process is running in this run folder."""


def lock_run_folder(run_dir: str | Path) -> Path:
    """Take ``run_dir``'s lock for this process (creating the folder); raise ``RunFolderLocked`` naming the holder
    (pid, host, start time) when another process has it."""
    run_dir = Path(run_dir).resolve()
    if run_dir in _held:
        return run_dir / LOCK_NAME
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK_NAME
    f = open(path, "a+")  # noqa: SIM115  (kept open: closing it releases the lock)
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip()
        f.close()
        try:
            h = json.loads(holder)
            who = f"pid {h['pid']} on host {h['host']} (started {h['started']})"
        except (ValueError, KeyError, TypeError):
            who = f"another process (lock file says {holder!r})"
        raise RunFolderLocked(f"run folder {run_dir} is in use by {who}; wait for it to end or choose another "
                              f"run folder (hydra.run.dir=... or run_dir=...)") from None
    f.seek(0)
    f.truncate()
    f.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n")
    f.flush()
    _held[run_dir] = f
    return path


def release_run_locks() -> None:
    """Release every run folder this process holds (the lock files stay; their text is only informative)."""
    while _held:
        _, f = _held.popitem()
        f.close()
