"""The one check every writer makes before it writes: an output never destroys an input.

``--overwrite`` replaces what a user asked to replace, never what the command reads, what a
dataset or a run is made of, or the repository itself. ``refuse_destructive_output`` refuses,
in one line (an ``InputError``), an output that resolves (through symlinks, ``..`` and hard
links) to:

* any input of the same command, or a file inside an input folder;
* a file inside a dataset folder (one holding ``dataset.json``, at any depth above it);
* a ``.ckpt`` file, or a file inside a ``checkpoints`` folder;
* a file tracked by git in the repository (or, for an output folder, a folder holding one).

No git needed: where ``git ls-files`` cannot run, the last rule is skipped.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterable
from functools import cache
from pathlib import Path

from stereo_lightning.dataset.manifest import CARD_NAME  # what makes a folder a dataset
from stereo_lightning.errors import InputError

CHECKPOINT_SUFFIX = ".ckpt"
CHECKPOINT_FOLDER = "checkpoints"


def refuse_destructive_output(
    out: str | os.PathLike,
    inputs: Iterable[str | os.PathLike | None] = (),
    *,
    what: str = "--out",
    folder: bool = False,
) -> None:
    """Refuse ``out`` (a file, or with ``folder`` a folder the command writes into) where
    writing it could destroy something that is not the user's to lose; see the module."""
    given = Path(out)
    resolved = Path(os.path.realpath(given))
    enclosing = (resolved, *resolved.parents) if folder else resolved.parents
    dataset = next((p for p in enclosing if (p / CARD_NAME).is_file()), None)
    if dataset is not None:
        raise InputError(
            f"{what} {given} is inside the dataset {dataset}; write outputs outside datasets"
        )
    for source in (Path(p) for p in inputs if p is not None):
        if _same(resolved, source):
            raise InputError(f"{what} {given} is the input {source}; choose another {what}")
        if source.is_dir() and resolved.is_relative_to(Path(os.path.realpath(source))):
            raise InputError(f"{what} {given} is inside the input {source}; choose another {what}")
    if not folder and (given.suffix == CHECKPOINT_SUFFIX or resolved.suffix == CHECKPOINT_SUFFIX):
        raise InputError(f"{what} {given} is a checkpoint (.ckpt); choose another {what}")
    near = (resolved, resolved.parent) if folder else (resolved.parent,)
    if any(p.name == CHECKPOINT_FOLDER for p in near):
        raise InputError(f"{what} {given} is inside a run's checkpoints; choose another {what}")
    tracked = _tracked_by_git(resolved, folder)
    if tracked is not None:
        raise InputError(
            f"{what} {given} would replace {tracked}, tracked by git; choose another {what}"
        )


def _same(resolved: Path, source: Path) -> bool:
    """Whether ``resolved`` is ``source``: the same path once resolved, or the same inode (a
    hard link)."""
    if resolved == Path(os.path.realpath(source)):
        return True
    try:
        return resolved.exists() and os.path.samefile(resolved, source)
    except OSError:
        return False


def _tracked_by_git(resolved: Path, folder: bool) -> str | None:
    """The repository file (relative path) that writing ``resolved`` would replace, if any."""
    from stereo_lightning.console import REPO

    root = Path(os.path.realpath(REPO))
    if not resolved.is_relative_to(root):
        return None
    relative = resolved.relative_to(root).as_posix()
    tracked = _tracked_files(str(root))
    if not folder:
        return relative if relative in tracked else None
    inside = "" if relative == "." else relative + "/"
    return next((f for f in sorted(tracked) if f.startswith(inside)), None)


@cache
def _tracked_files(root: str) -> frozenset[str]:
    """The repository's tracked files; none where git is missing or the tree is no checkout
    (an installed copy): the other rules still hold there."""
    try:
        listed = subprocess.run(
            ["git", "-C", root, "ls-files", "-z"], capture_output=True, timeout=30, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return frozenset()
    return frozenset(name for name in listed.stdout.decode(errors="replace").split("\0") if name)
