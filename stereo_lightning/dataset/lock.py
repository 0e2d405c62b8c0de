"""One render at a time per dataset shard (and one fit per run folder): a lock file in the
output folder.

``.render-shard-I-of-N.lock`` holds the owner's host name and process id. A second render of
the same shard into the same folder is refused at once, naming the owner; a lock whose process
is gone (a killed render) is stale and taken over, so it never blocks a resume. Different shards
of one dataset lock separately, so a job array can fill one folder from many machines.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path


class LockHeld(RuntimeError):
    """Another live render owns the shard."""


def lock_path(out: Path, shard: tuple[int, int]) -> Path:
    return Path(out) / f".render-shard-{shard[0]}-of-{shard[1]}.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process: alive
    return True


class FolderLock:
    """A lock file whose owner ``activity`` writes the folder ("rendered", "trained")."""

    def __init__(self, path: Path, activity: str = "rendered"):
        self.path, self.activity = Path(path), activity
        self.owned = False

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        owner = {"host": socket.gethostname(), "pid": os.getpid(), "started": time.time()}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._refuse_if_held()
                self.path.unlink(missing_ok=True)  # stale: its render is gone
                continue
            with os.fdopen(fd, "w") as handle:
                json.dump(owner, handle)
            self.owned = True
            return
        raise LockHeld(f"{self.path}: could not take the lock")

    def _refuse_if_held(self) -> None:
        """Raise LockHeld when the lock's owner is alive (or on another host); return when
        the lock is stale."""
        try:
            owner = json.loads(self.path.read_text())
            pid, host = int(owner["pid"]), str(owner["host"])
        except (OSError, ValueError, KeyError, TypeError):
            return  # unreadable: written by a process killed mid-write
        if host != socket.gethostname():
            raise LockHeld(
                f"{self.path.parent} is being {self.activity} by process {pid} on {host}; "
                f"if that process is gone, delete {self.path.name}"
            )
        if pid != os.getpid() and _alive(pid):
            raise LockHeld(
                f"{self.path.parent} is being {self.activity} by process {pid} "
                f"(lock {self.path.name}); wait for it or stop it"
            )

    def release(self) -> None:
        if self.owned:
            self.path.unlink(missing_ok=True)
            self.owned = False

    def __enter__(self) -> RenderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


class RenderLock(FolderLock):
    def __init__(self, out: Path, shard: tuple[int, int]):
        super().__init__(lock_path(out, shard), "rendered")
