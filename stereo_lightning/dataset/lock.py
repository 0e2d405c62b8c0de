"""One render at a time per dataset shard (and one fit per run folder): a lock file in the
output folder, held by the kernel.

``.render-shard-I-of-N.lock`` holds the owner's host name and process id, and the owner holds
an ``flock`` on it for as long as it runs. A second render of the same shard into the same
folder is refused at once, naming the owner. The kernel drops the flock the moment its holder
dies (a ``kill -9`` included, before its parent has even reaped it), so a killed render's lock
is seen stale at once and taken over: it never blocks a resume. Different shards of one dataset
lock separately, so a job array can fill one folder from many machines.

``CardLock`` is the one lock all shards of a dataset share: whichever shard starts first writes
the card under it, and the others wait for it and then check the card against their own plan.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

CARD_LOCK_NAME = ".render-card.lock"

# Locks this process holds, by path: a process taking a lock it already holds (a second fit in
# one interpreter) takes it over rather than waiting on itself.
_HELD: dict[str, FolderLock] = {}


class LockHeld(RuntimeError):
    """Another live render owns the shard."""


def lock_path(out: Path, shard: tuple[int, int]) -> Path:
    return Path(out) / f".render-shard-{shard[0]}-of-{shard[1]}.lock"


def other_renders(out: Path) -> list[int]:
    """Process ids of this host's other renders into ``out`` that are still running, by the
    ids their shard locks record: what a render must not pull a card from under. (A process
    killed this instant may still count for a moment; here that errs on the safe side.)"""
    found = []
    for path in Path(out).glob(".render-shard-*.lock"):
        owner = FolderLock(path)._owner()
        if owner and owner[1] == socket.gethostname() and owner[0] != os.getpid():
            if process_alive(owner[0]):
                found.append(owner[0])
    return found


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is running (a zombie counts as running: where
    that matters, hold a kernel lock instead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process: alive
    return True


def _open_locked(path: Path, wait: bool) -> int | None:
    """An fd of ``path`` holding its flock, or None when another process holds it (and not
    ``wait``). A holder that released and removed the file between our open and our flock
    leaves us holding an orphan inode: open it again."""
    while True:
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _release(path: Path, fd: int) -> None:
    """Remove the file while still holding it (a waiter then finds its inode orphaned)."""
    path.unlink(missing_ok=True)
    os.close(fd)


class FolderLock:
    """A lock file whose owner ``activity`` writes the folder ("rendered", "trained")."""

    def __init__(self, path: Path, activity: str = "rendered"):
        self.path, self.activity = Path(path), activity
        self._fd: int | None = None

    @property
    def owned(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if str(self.path) in _HELD:
            _HELD[str(self.path)].release()
        fd = _open_locked(self.path, wait=False)
        if fd is None:
            raise LockHeld(self._held_message())
        try:
            self._refuse_if_another_hosts(fd)
            owner = {"host": socket.gethostname(), "pid": os.getpid(), "started": time.time()}
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(owner).encode(), 0)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        _HELD[str(self.path)] = self

    def _owner(self, fd: int | None = None) -> tuple[int, str] | None:
        try:
            text = os.pread(fd, 4096, 0) if fd is not None else self.path.read_bytes()
            owner = json.loads(text)
            return int(owner["pid"]), str(owner["host"])
        except (OSError, ValueError, KeyError, TypeError):
            return None  # empty or cut short: its writer died mid-write

    def _held_message(self) -> str:
        pid = (self._owner() or ("another process", ""))[0]
        return (
            f"{self.path.parent} is being {self.activity} by process {pid} "
            f"(lock {self.path.name}); wait for it or stop it"
        )

    def _refuse_if_another_hosts(self, fd: int) -> None:
        """The flock was free: the holder on this host is gone. One recorded by another host
        may be alive on a filesystem whose locks do not reach across hosts: refused."""
        owner = self._owner(fd)
        if owner is not None and owner[1] != socket.gethostname():
            raise LockHeld(
                f"{self.path.parent} is being {self.activity} by process {owner[0]} on "
                f"{owner[1]}; if that process is gone, delete {self.path.name}"
            )

    def release(self) -> None:
        if self._fd is not None:
            _release(self.path, self._fd)
            self._fd = None
            _HELD.pop(str(self.path), None)

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


class RenderLock(FolderLock):
    def __init__(self, out: Path, shard: tuple[int, int]):
        super().__init__(lock_path(out, shard), "rendered")


class CardLock:
    """Held while a render reads or writes a dataset's card: one shard at a time, the others
    wait (a card is written in milliseconds). Removed on release, like the shard locks."""

    def __init__(self, out: Path):
        self.path = Path(out) / CARD_LOCK_NAME
        self._fd: int | None = None

    def __enter__(self) -> CardLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = _open_locked(self.path, wait=True)
        return self

    def __exit__(self, *exc) -> None:
        _release(self.path, self._fd)
        self._fd = None
