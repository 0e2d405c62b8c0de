"""Which rendered frames are complete: sizes and checksums written beside the images.

A frame counts as complete only when every one of its files is on disk with the size and
SHA-256 recorded when it was written. The records live in one JSON-lines file per sequence
folder (``images/<sequence>/.frames.jsonl``), appended by the one process that renders that
sequence, one line per frame, after the frame's files have their final names. A line cut short
by a kill is ignored, so its frame is rendered again.

Before a file is recorded its bytes are checked (``check_image``): a zero-byte or truncated
PNG (no IEND chunk) or EXR (no magic number) is refused. That is what a full disk leaves behind
when the renderer does not report the failed write.

Frames on disk without a record (datasets rendered before records existed) are checked the same
way and, when whole, adopted: their record is written then.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

RECORDS_NAME = ".frames.jsonl"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"  # the IEND chunk's type and CRC close every complete PNG
EXR_MAGIC = b"\x76\x2f\x31\x01"


class BrokenFile(ValueError):
    """A written file that cannot be a complete image."""


def check_image(path: Path) -> None:
    """Refuse a file that is empty or cut short; cheap (reads its first and last bytes)."""
    size = path.stat().st_size
    if size == 0:
        raise BrokenFile(f"{path}: zero bytes")
    with path.open("rb") as handle:
        head = handle.read(8)
        handle.seek(max(0, size - len(PNG_END)))
        tail = handle.read()
    suffix = path.suffix.lower()
    if suffix == ".png" and (head != PNG_SIGNATURE or tail != PNG_END):
        raise BrokenFile(f"{path}: truncated or not a PNG ({size} bytes)")
    if suffix == ".exr" and head[:4] != EXR_MAGIC:
        raise BrokenFile(f"{path}: not an OpenEXR file ({size} bytes)")


def _is_whole(path: Path) -> bool:
    try:
        check_image(path)
    except BrokenFile:
        return False
    return True


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def file_record(out: Path, relative: str) -> list:
    """[bytes, sha256] of one checked file."""
    path = out / relative
    check_image(path)
    return [path.stat().st_size, digest(path)]


def append_frame(out: Path, relatives: list[str]) -> None:
    """Record one frame's files (already under their final names) in its folder's records."""
    folder = (out / relatives[0]).parent
    line = json.dumps({rel: file_record(out, rel) for rel in relatives}, sort_keys=True)
    with (folder / RECORDS_NAME).open("a") as handle:
        handle.write(line + "\n")
        handle.flush()
        os.fsync(handle.fileno())


def load_records(folder: Path) -> dict[str, list]:
    """relative path → [bytes, sha256] for every frame recorded in ``folder``."""
    path = Path(folder) / RECORDS_NAME
    records: dict[str, list] = {}
    if not path.is_file():
        return records
    for line in path.read_text(errors="replace").splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue  # cut short by a kill: that frame is not complete
        if isinstance(entry, dict):
            records.update(entry)
    return records


def frame_verified(out: Path, relatives: list[str], records: dict[str, list]) -> bool:
    """Every file of the frame exists with its recorded size and checksum. A frame with no
    record at all is checked for completeness and adopted (its record appended)."""
    paths = [out / rel for rel in relatives]
    if not all(p.is_file() for p in paths):
        return False
    if not any(rel in records for rel in relatives):
        try:
            append_frame(out, relatives)
        except BrokenFile:
            return False
        except OSError:  # read-only storage: whole, but its record cannot be kept
            return all(_is_whole(p) for p in paths)
        records.update(load_records(paths[0].parent))
        return True
    for rel, path in zip(relatives, paths, strict=True):
        stored = records.get(rel)
        if stored is None or path.stat().st_size != stored[0] or digest(path) != stored[1]:
            return False
    return True
