"""Decode and resize a dataset split once, into uint8 memmaps that training slices for free.

Layout: ``<dataset>/cache/<split>-<W>x<H>-<view>[-gray][-f<T>]-<key>/`` holding
``images.npy`` (N, H, W, C) or (N, T, H, W, C), ``labels.npy`` (N, 3) float32 metres,
``attitudes.npy`` (N, 3) float32 roll, pitch, yaw in degrees,
``sample_ids.npy`` and ``sequence_ids.npy`` (N,) int64 and ``meta.json``. The key hashes the
manifest rows used, the size, view, colour, frame count and the preprocessing code, so any
change to one of them builds a new cache (and the stale one of the same split/size/view is
removed). A cache folder is built under a temporary name and renamed when complete, so a
reader never sees half of one.

Every problem with the data is raised at set-up, before training starts, as a `DataError`
whose message is one line naming the file or column.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from stereo_lightning.data.randomise import TrainDegradations
from stereo_lightning.dataset import Dataset, DatasetError
from stereo_lightning.dataset.manifest import (
    ATTITUDE_COLUMNS,
    LABEL_COLUMNS,
    ManifestError,
)

CACHE_DIR = "cache"
VIEWS = ("diff", "left", "right", "pair")  # pair: left and right stacked on channels
COLUMNS = (
    "sample_id",
    "sequence_id",
    "frame_index",
    *LABEL_COLUMNS,
    *ATTITUDE_COLUMNS,
    "split",
    "left_path",
    "right_path",
)
LAYOUT_VERSION = 2  # bump when the files written here change meaning (2: attitudes.npy)


class DataError(ManifestError):
    """Unusable data: the message is one line naming the file or column at fault."""


@dataclass(frozen=True)
class SplitArrays:
    """One split, decoded: arrays are row-aligned; images is a read-only memmap."""

    images: np.ndarray
    labels: np.ndarray
    sample_ids: np.ndarray
    sequence_ids: np.ndarray
    cache_dir: Path
    attitudes: np.ndarray | None = None  # (N, 3) roll, pitch, yaw in degrees

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def images_path(self) -> Path:
        return self.cache_dir / "images.npy"

    def label_range(self, axis: int) -> tuple[float, float]:
        column = self.labels[:, axis]
        return float(column.min()), float(column.max())

    @property
    def x_range(self) -> tuple[float, float]:
        return self.label_range(0)

    @property
    def y_range(self) -> tuple[float, float]:
        return self.label_range(1)

    @property
    def z_range(self) -> tuple[float, float]:
        return self.label_range(2)


@dataclass(frozen=True)
class Preparation:
    """How each decoded frame becomes a network's input: resized to ``size`` (W, H), the
    ``view`` of VIEWS, in grey or in colour."""

    size: tuple[int, int]
    view: str
    grayscale: bool


@dataclass(frozen=True)
class ArrayOptions:
    """``load_split_arrays``' keywords. `size` is (W, H). `frames` > 1 groups rows into
    sequences by sequence_id, ordered by frame_index; the label and sample_id are those of the
    last frame. `last_frame_only` keeps one row per sequence, its last frame: the pair a
    CNN-LSTM's answer is compared on. `dataset_name`, when given, must be the name recorded in
    the manifest. `workers`: decoding threads (default: one per CPU). `cache_root` is where
    the cache lives (default: see `default_cache_root`). `degradations` (domain
    randomisation, see `stereo_lightning.data.randomise`) degrades each sample's images per
    draw before preprocessing, ``degradations.copies`` draws per sample."""

    size: tuple[int, int] = (320, 180)
    view: str = "diff"
    grayscale: bool = False
    frames: int = 1
    dataset_name: str | None = None
    workers: int | None = None
    last_frame_only: bool = False
    cache_root: Path | None = None
    degradations: TrainDegradations | None = None


def load_split_arrays(root: Path, split: str, **options) -> SplitArrays:
    """The split's arrays, from the cache when it is current, else decoded now; ``options``
    are the fields of ArrayOptions."""
    o = ArrayOptions(**options)
    size, view, grayscale, frames = o.size, o.view, o.grayscale, o.frames
    last_frame_only, degradations, cache_root = o.last_frame_only, o.degradations, o.cache_root
    root = Path(root)
    if view not in VIEWS:
        raise DataError(f"view {view!r} is not one of {', '.join(VIEWS)}")
    if frames < 1:
        raise DataError(f"frames must be at least 1, got {frames}")
    size = (int(size[0]), int(size[1]))
    if last_frame_only and frames != 1:
        raise DataError(f"last_frame_only selects single frames; frames is {frames}")
    rows = _split_rows(root, split, o.dataset_name)
    if last_frame_only:
        rows = _last_frames(rows)
    samples = _group_into_samples(root, rows, frames)
    descriptor = f"{split}-{size[0]}x{size[1]}-{view}" + ("-gray" if grayscale else "")
    descriptor += f"-f{frames}" if frames > 1 else ""
    descriptor += "-last" if last_frame_only else ""
    transform = None
    if degradations is not None:
        descriptor += "-randomised"
        samples = _replicate(samples, degradations.copies)
        transform = _randomiser(root, samples, degradations)
    key = _cache_key(rows, descriptor, _randomisation_version(degradations))
    cache_root = Path(cache_root) if cache_root is not None else default_cache_root(root)
    cache_dir = cache_root / f"{descriptor}-{key}"
    if (cache_dir / "meta.json").exists() and not _built_from(cache_dir, samples):
        shutil.rmtree(cache_dir)  # edited since it was built: what it holds is not trusted
    if not (cache_dir / "meta.json").exists():
        try:
            prepared = Preparation(size, view, grayscale)
            _build(root, cache_dir, samples, prepared, o.workers, transform)
        except OSError as error:
            raise DataError(
                f"cannot write the decoded cache into {cache_root} ({error.strerror or error}); "
                "give data.init_args.cache_dir a writable folder"
            ) from None
        _remove_stale(cache_root, descriptor, keep=cache_dir)
    return _open(cache_dir)


def default_cache_root(root: Path) -> Path:
    """``<dataset>/cache`` when the dataset folder is writable; for a read-only dataset, a
    folder of its own under the user's cache ($XDG_CACHE_HOME or ~/.cache)."""
    root = Path(root)
    inside = root / CACHE_DIR
    if os.access(inside if inside.exists() else root, os.W_OK):
        return inside
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    tag = hashlib.sha256(str(root.resolve()).encode()).hexdigest()[:12]
    return base / "stereo_lightning" / f"{root.name}-{tag}"


@dataclass(frozen=True)
class _Samples:
    """Per sample: the image paths of each frame (N, T) and the last frame's labels/ids."""

    left: list[list[str]]
    right: list[list[str]]
    labels: np.ndarray
    sample_ids: np.ndarray
    sequence_ids: np.ndarray
    attitudes: np.ndarray
    copy_index: np.ndarray | None = None  # which randomisation draw each sample is


def _replicate(samples: _Samples, copies: int) -> _Samples:
    """``copies`` consecutive blocks of the samples, block k to get draw k."""
    return _Samples(
        left=samples.left * copies,
        right=samples.right * copies,
        labels=np.tile(samples.labels, (copies, 1)),
        sample_ids=np.tile(samples.sample_ids, copies),
        sequence_ids=np.tile(samples.sequence_ids, copies),
        attitudes=np.tile(samples.attitudes, (copies, 1)),
        copy_index=np.repeat(np.arange(copies), len(samples.labels)),
    )


def _randomiser(root: Path, samples: _Samples, degradations: TrainDegradations):
    """(left, right, sample, frame) → the degraded pair: the draw of its sequence and copy."""
    from stereo_lightning.data.randomise import degrade_pair

    card = Dataset(root).card(required=False) or {}
    seed = degradations.seed if degradations.seed is not None else card.get("seed")
    if seed is None or "camera" not in card:
        raise DataError(f"{root}: train_degradations need the dataset card's seed and camera")

    def transform(left, right, sample: int, frame: int):
        return degrade_pair(
            left, right, degradations, int(seed), int(samples.sequence_ids[sample]), frame,
            int(samples.copy_index[sample]), card["camera"],
        )  # fmt: skip

    return transform


def _randomisation_version(degradations: TrainDegradations | None) -> str:
    """The config and the degradation code: an edit to either rebuilds the cache."""
    if degradations is None:
        return ""
    from stereo_lightning.studio.degrade import code_version

    return f"{degradations.key}|{code_version()}"


def _split_rows(root: Path, split: str, dataset_name: str | None) -> pa.Table:
    try:
        table = Dataset(root).manifest(list(COLUMNS), dataset_name=dataset_name)
    except DatasetError as error:
        raise DataError(str(error)) from None
    rows = table.filter(pc.equal(table["split"], split))
    if rows.num_rows == 0:
        present = sorted(set(table["split"].to_pylist()))
        raise DataError(
            f"{root}: split {split!r} is empty (the manifest has {', '.join(present) or 'none'})"
        )
    for column in ("left_path", "right_path"):
        if rows[column].null_count:
            raise DataError(f"{root}: column {column!r} has empty paths in split {split!r}")
    return rows


def _last_frames(rows: pa.Table) -> pa.Table:
    """The row of each sequence with the highest frame_index."""
    sequence_ids = rows["sequence_id"].to_numpy()
    frame_index = rows["frame_index"].to_numpy()
    order = np.lexsort((frame_index, sequence_ids))
    is_last = np.r_[sequence_ids[order][1:] != sequence_ids[order][:-1], True]
    return rows.take(pa.array(np.sort(order[is_last])))


def _group_into_samples(root: Path, rows: pa.Table, frames: int) -> _Samples:
    order = np.lexsort(
        (
            rows["frame_index"].to_numpy(),
            rows["sequence_id"].to_numpy(),
        )
    )
    sequence_ids = rows["sequence_id"].to_numpy()[order]
    left = np.asarray(rows["left_path"].to_pylist(), dtype=object)[order]
    right = np.asarray(rows["right_path"].to_pylist(), dtype=object)[order]
    sample_ids = rows["sample_id"].to_numpy()[order]
    labels = np.stack([rows[c].to_numpy() for c in LABEL_COLUMNS], axis=1)[order]
    attitudes = np.stack([rows[c].to_numpy() for c in ATTITUDE_COLUMNS], axis=1)[order]
    if frames == 1:
        return _Samples(
            left=[[p] for p in left],
            right=[[p] for p in right],
            labels=labels.astype(np.float32),
            sample_ids=sample_ids.astype(np.int64),
            sequence_ids=sequence_ids.astype(np.int64),
            attitudes=attitudes.astype(np.float32),
        )
    starts = np.flatnonzero(np.r_[True, sequence_ids[1:] != sequence_ids[:-1]])
    counts = np.diff(np.r_[starts, len(sequence_ids)])
    if (counts != frames).any():
        bad = int(np.argmax(counts != frames))
        raise DataError(
            f"{root}: sequence_id {sequence_ids[starts[bad]]} has {counts[bad]} frames, "
            f"expected {frames}"
        )
    last = starts + frames - 1
    return _Samples(
        left=[list(left[s : s + frames]) for s in starts],
        right=[list(right[s : s + frames]) for s in starts],
        labels=labels[last].astype(np.float32),
        sample_ids=sample_ids[last].astype(np.int64),
        sequence_ids=sequence_ids[last].astype(np.int64),
        attitudes=attitudes[last].astype(np.float32),
    )


def _cache_key(rows: pa.Table, descriptor: str, extra: str = "") -> str:
    digest = hashlib.sha256()
    digest.update(f"{descriptor}|layout {LAYOUT_VERSION}|{_preprocessing_version()}".encode())
    if extra:
        digest.update(extra.encode())
    for column in COLUMNS:
        values = rows[column]
        if pa.types.is_string(values.type):
            digest.update("\0".join(values.to_pylist()).encode())
        else:
            digest.update(np.ascontiguousarray(values.to_numpy()).tobytes())
    return digest.hexdigest()[:16]


def _preprocessing_version() -> str:
    # The code itself is the version: any edit to the preprocessing rebuilds the caches.
    from stereo_lightning.models import preprocessing

    return hashlib.sha256(Path(preprocessing.__file__).read_bytes()).hexdigest()[:16]


def _build(
    root: Path,
    cache_dir: Path,
    samples: _Samples,
    prepared: Preparation,
    workers: int | None,
    transform=None,
) -> None:
    size, view, grayscale = prepared.size, prepared.view, prepared.grayscale
    for path_lists in (samples.left, samples.right):
        for paths in path_lists:
            for rel in paths:
                if not (root / rel).is_file():
                    raise DataError(f"{root / rel}: image missing")
    expected = Dataset(root).resolution()
    count, frames = len(samples.labels), len(samples.left[0])
    channels = (1 if grayscale else 3) * (2 if view == "pair" else 1)
    width, height = size
    shape = (count, height, width, channels)
    if frames > 1:
        shape = (count, frames, height, width, channels)
    tmp = cache_dir.with_name(f".{cache_dir.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        images = np.lib.format.open_memmap(tmp / "images.npy", "w+", np.uint8, shape)
        flat = images.reshape(count * frames, height, width, channels)
        _decode_into(flat, root, samples, expected, prepared, workers, transform)
        images.flush()
        del images  # close the map before the folder is renamed
        np.save(tmp / "labels.npy", samples.labels)
        np.save(tmp / "attitudes.npy", samples.attitudes)
        np.save(tmp / "sample_ids.npy", samples.sample_ids)
        np.save(tmp / "sequence_ids.npy", samples.sequence_ids)
        meta = {
            "count": count,
            "frames": frames,
            "size": list(size),
            "view": view,
            "grayscale": grayscale,
            "layout_version": LAYOUT_VERSION,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
        try:
            os.replace(tmp, cache_dir)
        except OSError:
            # Another process finished the same cache first; theirs is as good as ours.
            if not (cache_dir / "meta.json").exists():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _decode_into(
    flat: np.ndarray, root, samples, expected, prepared: Preparation, workers, transform=None
) -> None:
    """Decode every frame into its row of `flat` (N·T rows), on threads: OpenCV's decoding
    and resizing release the GIL. `transform` (left, right, sample, frame) → (left, right)
    runs on the decoded images first."""
    from stereo_lightning.models import preprocessing

    frames = len(samples.left[0])
    dataset = Dataset(root)  # one per build: each folder's frame records read once

    def decode_one(index: int) -> None:
        sample, frame = divmod(index, frames)
        left = _decode(root, samples.left[sample][frame], expected, dataset)
        right = _decode(root, samples.right[sample][frame], expected, dataset)
        if transform is not None:
            left, right = transform(left, right, sample, frame)
        flat[index] = _prepare(
            preprocessing, left, right, prepared.size, prepared.view, prepared.grayscale
        )

    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        try:
            for _ in pool.map(decode_one, range(len(flat))):
                pass
        except BaseException:
            pool.shutdown(cancel_futures=True)  # stop at the first bad file
            raise


def _decode(root: Path, relative: str, expected: tuple[int, int] | None, data: Dataset):
    path = Path(root) / relative
    try:  # checked against the render's record as it is read: the cache is built once
        raw = np.frombuffer(data.image_bytes(relative), dtype=np.uint8)
    except DatasetError as error:
        raise DataError(str(error)) from None
    image = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if image is None:
        raise DataError(f"{path}: image truncated or unreadable")
    if expected is not None and (image.shape[1], image.shape[0]) != expected:
        raise DataError(
            f"{path}: image is {image.shape[1]}x{image.shape[0]}, the dataset card says "
            f"{expected[0]}x{expected[1]}"
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _prepare(preprocessing, left, right, size, view, grayscale) -> np.ndarray:
    # The same steps as the live predictor's (difference first, then resize): one module.
    width, height = size
    if view == "pair":
        halves = [_prepare(preprocessing, left, right, size, side, grayscale)
                  for side in ("left", "right")]  # fmt: skip
        return np.concatenate(halves, axis=-1)
    if view == "diff":
        image = preprocessing.difference_image_uint8(left, right)
    else:
        image = left if view == "left" else right
    image = preprocessing.resize_area(image, height, width)
    if grayscale:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image.reshape(height, width, -1)


def _remove_stale(cache_root: Path, descriptor: str, keep: Path) -> None:
    for other in cache_root.glob(f"{descriptor}-*"):
        suffix = other.name[len(descriptor) + 1 :]
        if other != keep and other.is_dir() and "-" not in suffix:
            shutil.rmtree(other, ignore_errors=True)


def _built_from(cache_dir: Path, samples: _Samples) -> bool:
    """Whether the cache's labels, attitudes and ids are the manifest's rows it is keyed by
    (an edited labels.npy would train on wrong targets); its images are as written when its
    frames' checksums were checked, and not hashed again on every open."""
    try:
        arrays = _open(cache_dir)
    except (OSError, ValueError):
        return False
    expected = (samples.labels, samples.attitudes, samples.sample_ids, samples.sequence_ids)
    found = (arrays.labels, arrays.attitudes, arrays.sample_ids, arrays.sequence_ids)
    return len(arrays.images) == len(samples.labels) and all(
        a.shape == b.shape and np.array_equal(a, b) for a, b in zip(expected, found, strict=True)
    )


def _open(cache_dir: Path) -> SplitArrays:
    return SplitArrays(
        images=np.load(cache_dir / "images.npy", mmap_mode="r"),
        labels=np.load(cache_dir / "labels.npy"),
        attitudes=np.load(cache_dir / "attitudes.npy"),
        sample_ids=np.load(cache_dir / "sample_ids.npy"),
        sequence_ids=np.load(cache_dir / "sequence_ids.npy"),
        cache_dir=cache_dir,
    )
