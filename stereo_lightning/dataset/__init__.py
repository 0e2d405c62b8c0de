"""One rendered dataset folder, read one way: card, manifest, rig, splits, model cloud.

Every command that reads a dataset (training caches, the SVR, SGBM + ICP, the evaluation, the
robustness report, degrade, preview, resumed renders) opens it as ``Dataset(root)``, so a
missing or broken file means the same thing everywhere: a ``DatasetError`` (an InputError:
one line naming the file, exit 2). The one exception is asked for by name:
``card(required=False)`` is None for a folder with no card yet (a render about to start).
The format itself is docs/reference/data-format.md; this package holds all of it: the
manifest schema (``manifest``), the card (``card``), the frames' checksums
(``frame_records``) and the lock a writer holds on a folder (``lock``). Pure Python (no
torch, no bpy): Blender's interpreter reads and writes datasets through it too.
"""

from __future__ import annotations

import hashlib
import json
import threading
from functools import cached_property
from pathlib import Path

import numpy as np
import pyarrow as pa

from stereo_lightning.dataset.frame_records import RECORDS_NAME, load_records
from stereo_lightning.dataset.manifest import (
    CARD_NAME,
    LABEL_COLUMNS,
    MANIFEST_DIR,
    SHARD_FILE,
    SPLITS,
    ManifestError,
    read_manifest,
)
from stereo_lightning.errors import InputError
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.rig_error import error_for_sequence


class DatasetError(InputError):
    """A dataset folder that cannot be used; the message names the file and the problem."""


class Dataset:
    def __init__(self, root: Path | str):
        self.root = Path(root)
        self._folder_records: dict[Path, dict[str, list]] = {}
        self._records_lock = threading.Lock()

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r})"

    # -- the card ------------------------------------------------------------------------------
    @property
    def card_path(self) -> Path:
        return self.root / CARD_NAME

    def card(self, required: bool = True) -> dict | None:
        """The card (dataset.json). Missing: DatasetError, or None when not ``required``;
        unreadable or not a card of this project: DatasetError either way."""
        path = self.card_path
        if not path.is_file():
            if required:
                raise DatasetError(f"{path}: no dataset card")
            return None
        try:
            card = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise DatasetError(f"{path}: unreadable dataset card ({error})") from None
        if not isinstance(card, dict) or "name" not in card:
            raise DatasetError(f"{path}: not a dataset card of this project")
        # Here, not at the top: the card module writes cards from a studio config, and the
        # studio's plan imports this package's manifest.
        from stereo_lightning.dataset.card import DIGEST_KEY, card_digest

        stored = card.get(DIGEST_KEY)
        if stored is None:
            # Without one an edit (a doubled baseline) cannot be told from what was rendered.
            raise DatasetError(
                f"{path}: the card has no digest, so it cannot be checked against what was "
                "rendered; render the dataset again"
            )
        if stored != card_digest(card):
            raise DatasetError(
                f"{path}: edited after it was written (its digest no longer matches); the "
                "images were rendered with the values it had: restore it or render again"
            )
        return card

    def card_or_raise(self, error: type[Exception], missing: str) -> dict:
        """The card, any problem with it raised as ``error``, and ``missing`` when there is
        none: for a command that names its own input in its refusals."""
        try:
            card = self.card(required=False)
        except ValueError as problem:
            raise error(str(problem)) from None
        if card is None:
            raise error(missing)
        return card

    @cached_property
    def name(self) -> str:
        return self.card()["name"]

    def resolution(self) -> tuple[int, int] | None:
        """(W, H) the card promises for every image; None without a card or a camera."""
        card = self.card(required=False) or {}
        resolution = (card.get("camera") or {}).get("resolution")
        return None if resolution is None else (int(resolution[0]), int(resolution[1]))

    # -- the rig -------------------------------------------------------------------------------
    def rig(self, required: bool = True) -> StereoRig | None:
        """The nominal rig (what every model and SGBM assume), checked against the card's K;
        a card without one: DatasetError, or None when not ``required``."""
        card = self.card()
        if _rig_section(card) is None and not required:
            return None
        return rig_from_card(card, str(self.card_path))

    def true_rig(self, sequence_id: int) -> StereoRig:
        """The rig one sequence was truly rendered with (calibration error; studio/rig_error.py)."""
        card = self.card()
        error = ((card.get("config") or {}).get("camera") or {}).get("right_error") or {}
        return self.rig().with_error(error_for_sequence(error, int(card["seed"]), sequence_id))

    # -- the manifest --------------------------------------------------------------------------
    def manifest(
        self,
        columns: list[str] | None = None,
        split: str | None = None,
        dataset_name: str | None = None,
    ) -> pa.Table:
        """The manifest's rows (sorted by sample_id), refused if it names another dataset than
        ``dataset_name`` (default: the card's); optionally only ``columns`` and one ``split``."""
        card = self.card(required=False)
        if dataset_name is None:
            dataset_name = card["name"] if card else None
        wanted = None if columns is None else list(dict.fromkeys([*columns, *CHECKED_COLUMNS]))
        try:
            table = read_manifest(self.root, dataset_name, columns=wanted)
        except ManifestError as error:
            raise DatasetError(str(error)) from None
        check_manifest(self.root, table, card)
        if columns is not None:
            table = table.select(list(dict.fromkeys([*columns, "split"])))
        if split is not None:
            keep = np.asarray(table["split"].to_pylist(), dtype=object) == split
            if not keep.any():
                raise DatasetError(f"{self.root}: split {split!r} is empty or absent")
            table = table.filter(pa.array(keep))
        return table if columns is None or "split" in columns else table.drop(["split"])

    def split_counts(self) -> dict[str, int]:
        """Frames per split, from the manifest."""
        splits = self.manifest(["sample_id", "split"])["split"].to_pylist()
        names, counts = np.unique(np.asarray(splits, dtype=str), return_counts=True)
        return dict(zip(names.tolist(), counts.tolist(), strict=True))

    def labels(self, split: str | None = None) -> dict[str, np.ndarray]:
        """sample_id, sequence_id, x, y, z and split as arrays, optionally of one split."""
        table = self.manifest(["sample_id", "sequence_id", "x", "y", "z", "split"], split)
        return {name: table[name].to_numpy(zero_copy_only=False) for name in table.column_names}

    # -- the images ----------------------------------------------------------------------------
    def image_bytes(self, relative: str) -> bytes:
        """One image of the manifest, as the render wrote it: refused when its path leaves the
        dataset (absolute, ``..``, a symbolic link), when no frame record holds it, or when its
        bytes are not those recorded (swapped, edited or damaged since). Checked as it is
        read, so a job pays one SHA-256 per image it reads, nothing for the others."""
        path = self.root / relative
        _check_inside(self.root, relative)
        try:
            data = path.read_bytes()
        except OSError:
            raise DatasetError(f"{path}: image missing or unreadable") from None
        record = self._records(path.parent).get(relative)
        if record is None:
            raise DatasetError(
                f"{path}: no frame record ({path.parent / RECORDS_NAME}) holds it, so it cannot "
                "be checked against what was rendered; render the dataset again"
            )
        if hashlib.sha256(data).hexdigest() != record[1]:
            raise DatasetError(
                f"{path}: not the file the render wrote (its checksum differs from the "
                "dataset's record: swapped, edited or damaged since)"
            )
        return data

    def _records(self, folder: Path) -> dict[str, list]:
        with self._records_lock:  # the training cache reads images on threads
            if folder not in self._folder_records:
                self._folder_records[folder] = load_records(folder)
            return self._folder_records[folder]


# What every read of the manifest checks, whatever columns the job asked for.
CHECKED_COLUMNS = ("sample_id", "split", *LABEL_COLUMNS)


def check_manifest(root: Path, table: pa.Table, card: dict | None) -> None:
    """The manifest's rows as a job may trust them: known splits, finite labels, each
    sample once (a duplicated row or shard is not trained on twice), and, where the card
    records its splits' sizes, every frame of them (a deleted row is not dropped silently)."""
    folder = Path(root) / MANIFEST_DIR
    _check_shard_files(folder)
    splits = np.asarray(table["split"].to_pylist(), dtype=object)
    unknown = sorted({str(name) for name in splits if name not in SPLITS})
    if unknown:
        raise DatasetError(f"{folder}: split {unknown[0]!r} is not one of {', '.join(SPLITS)}")
    for column in LABEL_COLUMNS:
        values = table[column].to_numpy(zero_copy_only=False).astype(np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            sample = table["sample_id"][int(np.argmax(bad))].as_py()
            raise DatasetError(
                f"{folder}: label {column!r} is NaN or infinite at sample_id {sample}"
            )
    ids = table["sample_id"].to_numpy()  # sorted by read_manifest
    repeated = ids[1:][ids[1:] == ids[:-1]]
    if len(repeated):
        raise DatasetError(
            f"{folder}: sample_id {int(repeated[0])} appears more than once (a duplicated row "
            "or shard)"
        )
    recorded = (card or {}).get("splits")
    if isinstance(recorded, dict):
        names, counts = np.unique(splits.astype(str), return_counts=True)
        found = dict(zip(names.tolist(), counts.tolist(), strict=True))
        for name, entry in recorded.items():
            expected = entry.get("frames") if isinstance(entry, dict) else None
            if expected is not None and found.get(name, 0) != expected:
                raise DatasetError(
                    f"{folder}: split {name!r} has {found.get(name, 0)} frame(s), the card "
                    f"records {expected} (rows deleted, added, or shards missing)"
                )


def _check_shard_files(folder: Path) -> None:
    """Shards 0 … N-1 of one N, each once: a copied shard file or a missing one is refused
    (read_manifest reads every ``shard-*.parquet`` it finds)."""
    shards: dict[str, tuple[int, int]] = {}
    for path in sorted(folder.glob("shard-*.parquet")):
        match = SHARD_FILE.match(path.name)
        if match is None:
            raise DatasetError(f"{path}: not a shard of this manifest (copied, or renamed)")
        shards[path.name] = (int(match.group(1)), int(match.group(2)))
    counts = sorted({count for _, count in shards.values()})
    if len(counts) > 1:
        raise DatasetError(f"{folder}: shards of {counts[0]} and of {counts[1]} side by side")
    if counts:
        missing = sorted(set(range(counts[0])) - {index for index, _ in shards.values()})
        if missing:
            raise DatasetError(f"{folder}: shard {missing[0]} of {counts[0]} is missing")


def _check_inside(root: Path, relative: str) -> None:
    """A manifest's image path names a file in the dataset's own folders, nothing else."""
    parts = Path(relative).parts
    if Path(relative).is_absolute() or ".." in parts:
        raise DatasetError(f"{root}: image path {relative!r} leaves the dataset folder")
    node = Path(root)
    for part in parts:
        node = node / part
        if node.is_symlink():
            raise DatasetError(f"{node}: a symbolic link; a dataset's images are its own files")


def _rig_section(card: dict) -> dict | None:
    for key in ("camera", "rig"):
        section = card.get(key)
        if isinstance(section, dict) and "baseline_m" in section:
            return section
    return None


def rig_from_card(card: dict, source: str = CARD_NAME) -> StereoRig:
    """The card's nominal rig, checked against its recorded K (a card written with other
    conventions is refused rather than misread)."""
    section = _rig_section(card)
    if section is None:
        raise DatasetError(f"{source}: the card records no camera rig")
    try:
        width, height = (int(v) for v in section["resolution"])
        baseline = float(section["baseline_m"])
        hfov = section.get("hfov_deg")
        if hfov is None:
            focal = float(section["focal_px"])
            hfov = float(np.degrees(2 * np.arctan(width / 2 / focal)))
        rig = StereoRig(width, height, float(hfov), baseline)
    except (KeyError, TypeError, ValueError) as error:
        raise DatasetError(f"{source}: camera section incomplete or malformed ({error})") from None
    if "K" in section and not np.allclose(np.asarray(section["K"], float), rig.K, rtol=1e-6):
        raise DatasetError(f"{source}: recorded K disagrees with a {width}x{height}, {hfov}° rig")
    return rig
