"""The locks a render (one per shard, and the card's) and a fit take on their folder: held by
the kernel, so a killed holder's lock is free the moment it dies."""

import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from stereo_lightning.dataset.lock import (
    CardLock,
    FolderLock,
    LockHeld,
    RenderLock,
    lock_path,
    other_renders,
    process_alive,
)
from tests.helpers import REPO, until, wait_until_zombie

HOLD = (
    "import sys, time\nfrom stereo_lightning.dataset.lock import RenderLock\n"
    "RenderLock(sys.argv[1], (0, 2)).acquire()\nprint('held', flush=True)\ntime.sleep(60)\n"
)


def holder(out):
    """A process holding shard 0/2 of ``out`` until it is killed."""
    process = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], cwd=REPO,
                               stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert process.stdout.readline().strip() == "held"
    return process


def test_a_held_shard_is_refused_naming_its_holder_and_free_the_moment_it_is_killed(tmp_path):
    process = holder(tmp_path)
    try:
        with pytest.raises(LockHeld, match=f"being rendered by process {process.pid}"):
            RenderLock(tmp_path, (0, 2)).acquire()
        assert other_renders(tmp_path) == [process.pid]
        RenderLock(tmp_path, (1, 2)).acquire()  # another shard locks separately
        os.kill(process.pid, signal.SIGKILL)
        wait_until_zombie(process.pid)  # not reaped: a zombie that kill(pid, 0) still finds
        assert process_alive(process.pid)
        lock = RenderLock(tmp_path, (0, 2))

        def taken() -> bool:
            try:
                lock.acquire()  # with no wait for the dead to be reaped
            except LockHeld:
                return False
            return True

        until(taken)
        assert json.loads(lock_path(tmp_path, (0, 2)).read_text())["pid"] == os.getpid()
        lock.release()
        assert not lock_path(tmp_path, (0, 2)).exists()
    finally:
        process.kill()
        process.wait()
    assert not process_alive(process.pid)


def test_a_lock_recorded_by_another_host_is_not_taken(tmp_path):
    path = tmp_path / ".fit.lock"
    path.write_text(json.dumps({"host": f"{socket.gethostname()}-elsewhere", "pid": 7}))
    with pytest.raises(LockHeld, match=r"process 7 on .*-elsewhere; if that process is gone"):
        FolderLock(path, "trained").acquire()
    assert path.exists()


def test_a_process_takes_over_its_own_lock(tmp_path):
    first, second = FolderLock(tmp_path / ".fit.lock"), FolderLock(tmp_path / ".fit.lock")
    first.acquire()
    second.acquire()  # a second fit in one interpreter: not a wait on itself
    assert not first.owned
    first.release()  # nothing: the lock is the second's now
    assert (tmp_path / ".fit.lock").exists()
    second.release()
    assert not (tmp_path / ".fit.lock").exists()


def hold_card_lock(out, events):
    with CardLock(out):
        events.put(("in", os.getpid(), time.monotonic()))
        time.sleep(0.2)
        events.put(("out", os.getpid(), time.monotonic()))


def test_the_card_lock_lets_one_process_in_at_a_time(tmp_path):
    context = multiprocessing.get_context("spawn")
    events = context.Queue()
    processes = [context.Process(target=hold_card_lock, args=(tmp_path, events)) for _ in "ab"]
    for process in processes:
        process.start()
    found = [events.get(timeout=30) for _ in range(4)]
    for process in processes:
        process.join(timeout=30)
    kinds = [kind for kind, _, _ in sorted(found, key=lambda event: event[2])]
    assert kinds == ["in", "out", "in", "out"]
    assert not (tmp_path / ".render-card.lock").exists()
