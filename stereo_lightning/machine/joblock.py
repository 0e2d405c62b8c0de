"""One job at a time on one output: make gap, make curve and make reproduce share run folders,
datasets and benchmarks.json (the gap's whole-split fit is the curve's largest point), so two
of them running side by side would otherwise train one run, or render one dataset, twice at
once into the same files, or drop each other's records. A second job that reaches an output
another holds waits for it and then finds the output finished."""

from __future__ import annotations

import fcntl
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def lock_path(output: Path) -> Path:
    """The lock beside an output (not inside a folder: a render refuses a non-empty folder it
    did not write, and a run folder is made by the fit it guards; not the file itself, which
    is replaced whole)."""
    output = Path(output)
    return output.parent / f".{output.name}.lock"


@contextmanager
def held(output: Path, what: str, program: str) -> Iterator[None]:
    """Hold ``output`` for this job for the block's length; wait (with one line saying so)
    while another job holds it. The kernel drops the lock when its holder dies, so a killed
    job never leaves it held."""
    began = []

    def say_waiting():
        began.append(time.monotonic())
        print(f"[{program}] {what}: another job is on it; waiting for that job",
              file=sys.stderr, flush=True)  # fmt: skip

    with exclusive(output, on_wait=say_waiting):
        if began:
            minutes = (time.monotonic() - began[0]) / 60
            print(f"[{program}] {what}: the other job let go after {minutes:.0f} min",
                  file=sys.stderr, flush=True)  # fmt: skip
        yield


@contextmanager
def exclusive(output: Path, on_wait: Callable[[], None] | None = None) -> Iterator[None]:
    """Hold ``output`` for the block's length, waiting while another job holds it (after
    calling ``on_wait``, if given); silent, for writes of a moment such as merging records
    into one JSON file."""
    path = lock_path(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if on_wait is not None:
                on_wait()
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
