"""The project's one rule for bad input: one line naming the problem, exit status 2.

Every error a user's input can cause (a config key that does not exist, a value out of range,
a missing or truncated file, a dataset, manifest or checkpoint of another kind) is an
``InputError``; its message is the whole line. An output that cannot be written (full,
read-only, forbidden) is the user's to fix too: an ``OutputError``, or the ``OSError`` itself.
``exit_on_input_error`` is the one handler every job's ``main`` is wrapped in, and
``OneLineParser`` the one argparse parser whose refusals are one line. Pure Python: Blender's
interpreter imports it too.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path

EXIT_INPUT_ERROR = 2
# An output that cannot be written (read-only, forbidden, full) is the user's to fix, as bad
# input is: one line, exit 2, never a traceback.
WRITE_ERRNOS = (errno.EACCES, errno.EROFS, errno.ENOSPC, errno.EPERM, errno.EDQUOT)
# A file where the output's folder should be: open() says ENOTDIR, mkdir() EEXIST.
IN_THE_WAY_ERRNOS = (errno.ENOTDIR, errno.EEXIST)
# What every refusal of a checkpoint that is not data says, after the file's name.
CHECKPOINT_NOT_DATA = (
    "holds Python objects beyond weights and plain values; "
    "refused: a checkpoint is loaded as data, never as code"
)


class InputError(ValueError):
    """Bad input: the message is the one line printed; nothing already written is touched."""


class OutputError(InputError):
    """An output that cannot take what is written (full, read-only, no permission)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse prints its usage and then the error; a refusal here is exactly one line."""

    def error(self, message):
        print(f"{self.prog}: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT_ERROR)


def unwritable(error: BaseException | None) -> OSError | None:
    """The full, read-only or forbidden output behind ``error`` (or its causes), if any."""
    while error is not None:
        if isinstance(error, OSError) and error.errno in WRITE_ERRNOS + IN_THE_WAY_ERRNOS:
            return error
        error = error.__cause__ or error.__context__
    return None


def write_error_line(error: OSError) -> str:
    where = error.filename or "the output folder"
    if error.errno in IN_THE_WAY_ERRNOS:
        return f"cannot write {where}: a file stands where a folder is needed"
    return f"cannot write {where}: {error.strerror or os.strerror(error.errno)}"


def check_no_file_in_the_way(folder: Path, what: str = "--out") -> Path | None:
    """Refuse an output folder below a file (``a-file/out``): mkdir would say ENOTDIR from
    deep inside the job. Returns the nearest part of ``folder`` that exists."""
    folder = Path(folder)
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise InputError(f"{what} {folder}: {existing} is a file, not a folder")
    return existing


def check_writable_folder(folder: Path, what: str = "--out") -> None:
    """Refuse, before any work, an output folder that exists but cannot be written to: a job
    that runs for minutes must not fail only when it saves."""
    existing = check_no_file_in_the_way(folder, what)
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{what} {folder}: {existing} is not writable")


def check_parquet_out(out: Path, overwrite: bool, inputs: dict[str, Path]) -> None:
    """Refuse, before any work, an ``--out`` that is not a .parquet file, one that exists
    without ``overwrite``, one that is one of the ``inputs`` (flag → path), or one whose
    folder cannot be written to."""
    if out.suffix != ".parquet":
        raise InputError(f"--out {out}: give the .parquet file to write")
    if out.exists() and not overwrite:
        raise InputError(f"--out {out} exists; pass --overwrite or another --out")
    for flag, path in inputs.items():
        if out.resolve() == Path(path).resolve():
            raise InputError(f"--out {out} is the {flag} file; choose another --out")
    check_writable_folder(out.parent)


def exit_on_input_error(main: Callable[..., int]) -> Callable[..., int]:
    """A command's ``main`` that prints ``error: <message>`` and returns 2 on InputError or
    on an output it cannot write."""

    @wraps(main)
    def guarded(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except InputError as error:
            print(f"error: {error}", file=sys.stderr)
            return EXIT_INPUT_ERROR
        except OSError as error:
            if unwritable(error) is None:
                raise
            print(f"error: {write_error_line(unwritable(error))}", file=sys.stderr)
            return EXIT_INPUT_ERROR

    guarded.guards_input_errors = True  # what tests/test_errors.py looks for on every job
    return guarded
