"""Writing a file so that no reader ever sees half of it: under a temporary name beside it
(this process's, so two runs at once stay apart), then one rename over the final name."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq


def temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_atomically(path: Path, write: Callable[[Path], object]) -> None:
    """``write(temporary)`` writes the whole file; it then takes ``path``'s place at once."""
    tmp = temporary_name(path)
    write(tmp)
    os.replace(tmp, path)


def write_table(table: pa.Table, path: Path) -> None:
    """``table`` as Parquet at ``path``, atomically: a reader, or a run resumed after a kill,
    finds the old file or the whole new one. The folder must exist."""
    write_atomically(path, lambda tmp: pq.write_table(table, tmp))
