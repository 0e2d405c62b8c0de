"""Tiny fake datasets in the studio's real on-disk layout (manifest shards, PNGs, card).

The images are a stereo pinhole view of a bright disc standing in for the receiver, so the
position really is recoverable from |L − R|: a tiny network can learn it, and tests of learning
can fail. Rig as docs/thesis.md §1 (cameras at y = ±1 m, 90° HFOV, looking along +X).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from stereo_lightning.dataset.card import DIGEST_KEY, card_digest
from stereo_lightning.dataset.frame_records import append_frame
from stereo_lightning.dataset.manifest import (
    CARD_NAME,
    MANIFEST_DIR,
    OPTIONAL_DEFAULTS,
    schema_for,
    shard_name,
    write_shard,
)
from stereo_lightning.studio.camera import StereoRig

DISC_RADIUS_M = 3.0
SINGLE_SPLITS = {"train": 12, "val": 4, "val_offline": 4, "test": 4}
SEQUENCE_SPLITS = {"train": 6, "val": 3, "test": 3}


def project_disc(
    position, camera_y: float, size: tuple[int, int], background: np.ndarray
) -> np.ndarray:
    width, height = size
    focal = width / 2  # 90° HFOV
    x, y, z = position
    u = width / 2 - focal * (y - camera_y) / x
    v = height / 2 - focal * z / x
    radius = focal * DISC_RADIUS_M / x
    image = background.copy()
    shift = 4  # sub-pixel centre and radius, so small moves change the pixels
    cv2.circle(
        image,
        (round(u * 2**shift), round(v * 2**shift)),
        round(radius * 2**shift),
        (40, 200, 255),
        thickness=-1,
        lineType=cv2.LINE_AA,
        shift=shift,
    )
    return image


@dataclass(frozen=True)
class FakeOptions:
    """The rest of a fake dataset (``write_fake_dataset``'s keywords of these names): frames per
    sequence, the seed, the manifest's shards, and ``attitude_noise_deg``, roll, pitch and yaw
    drawn per sequence uniformly in ±that (labels only: the disc looks the same at every
    attitude), from an RNG of its own, so the images do not change."""

    frames: int = 4
    seed: int = 0
    shards: int = 2
    attitude_noise_deg: float = 0.0


@dataclass(frozen=True)
class FramePlace:
    """A frame's place in its sequence (``manifest_row``)."""

    sequence_id: int
    frame_index: int = 0
    time: float = 0.0


def write_fake_dataset(
    root: Path,
    name: str = "fake",
    kind: str = "single",
    splits: dict[str, int] | None = None,
    size: tuple[int, int] = (64, 36),
    **options,
) -> Path:
    """Write a dataset of `kind` "single" (pairs) or "sequence" (`frames` per sequence).

    `splits` counts pairs (single) or sequences (sequence) per split; ``options`` are the
    fields of FakeOptions.
    """
    o = FakeOptions(**options)
    frames, seed, shards, attitude_noise_deg = o.frames, o.seed, o.shards, o.attitude_noise_deg
    attitude_rng = np.random.default_rng(seed + 1)
    root = Path(root)
    rng = np.random.default_rng(seed)
    splits = dict(splits or (SINGLE_SPLITS if kind == "single" else SEQUENCE_SPLITS))
    per_sequence = 1 if kind == "single" else frames
    width, height = size
    background = rng.integers(0, 40, size=(height, width, 3), dtype=np.uint8)
    rows: dict[str, list] = {field: [] for field in schema_for(name).names}
    sequence_id = 0
    for split, count in splits.items():
        for _ in range(count):
            final = np.array([rng.uniform(12, 20), rng.uniform(-4, 4), rng.uniform(-2.5, 2.5)])
            velocity = np.array([-1.0, 0.5, 0.25]) * rng.uniform(0.2, 1.0)
            attitude = attitude_rng.uniform(-1, 1, 3) * attitude_noise_deg
            for frame in range(per_sequence):
                t = 0.25 * frame
                position = final - velocity * 0.25 * (per_sequence - 1) + velocity * t
                sample_id = sequence_id * per_sequence + frame
                paths = []
                for side, camera_y in (("left", 1.0), ("right", -1.0)):
                    rel = f"images/{split}/{sample_id:06d}_{side}.png"
                    (root / rel).parent.mkdir(parents=True, exist_ok=True)
                    cv2.imwrite(str(root / rel), project_disc(position, camera_y, size, background))
                    paths.append(rel)
                append_frame(root, paths)  # the checksums a render records
                values = manifest_row(
                    sample_id, split, position, paths, FramePlace(sequence_id, frame, t),
                    attitude=attitude, degradations=["ground"],
                )  # fmt: skip
                for field, value in values.items():
                    rows[field].append(value)
            sequence_id += 1
    table = pa.Table.from_pydict(rows, schema=schema_for(name))
    write_manifest(root, table, shards)
    # The rig project_disc draws with: 90° HFOV, cameras at y = ±1 m.
    card = {
        "name": name,
        "kind": kind,
        "seed": seed,
        "config": {"name": name, "seed": seed, "kind": kind},
        "camera": StereoRig(width, height, 90.0, 2.0).card(),
        "degradations": [],
    }
    write_card_only(root, card)
    return root


def record_frames(root: Path) -> None:
    """Record every manifest frame's files as they are now, as if rendered so: for a test
    that draws other images on purpose (a render of other light, a pair with nothing in it)."""
    from stereo_lightning.dataset.manifest import read_manifest

    for row in read_manifest(root, columns=["left_path", "right_path"]).to_pylist():
        append_frame(root, [row["left_path"], row["right_path"]])


def write_card_only(root: Path, card: dict) -> None:
    """``card`` as the dataset's dataset.json, with its digest (as a render writes it), and
    without the README a render writes beside it: what a test edits a card with."""
    card = {**card, DIGEST_KEY: card_digest(card)}
    (Path(root) / CARD_NAME).write_text(json.dumps(card, indent=2))


def manifest_row(
    sample_id: int,
    split: str,
    position,
    paths: list[str],
    place: FramePlace | None = None,
    attitude=(0.0, 0.0, 0.0),
    degradations: list[str] | None = None,
) -> dict:
    """One frame's manifest values: the given ones (no ``place``: a sequence of its own), no
    depth or masks, a perfect rig and the columns' other defaults."""
    place = place or FramePlace(sample_id)
    return {
        "sample_id": sample_id,
        "sequence_id": place.sequence_id,
        "frame_index": place.frame_index,
        "time": place.time,
        **{axis: float(v) for axis, v in zip("xyz", position, strict=True)},
        **{angle: float(v) for angle, v in zip(("roll", "pitch", "yaw"), attitude, strict=True)},
        "split": str(split),
        "left_path": paths[0],
        "right_path": paths[1],
        "left_depth_path": None,
        "right_depth_path": None,
        "left_mask_path": None,
        "right_mask_path": None,
        "degradations": list(degradations or []),
        **OPTIONAL_DEFAULTS,
    }


def write_manifest(root: Path, table: pa.Table, shards: int = 2) -> None:
    """Replace the manifest of `root` by `table`, split into `shards` shards."""
    folder = Path(root) / MANIFEST_DIR
    for old in folder.glob("shard-*.parquet"):
        old.unlink()
    bounds = np.linspace(0, table.num_rows, shards + 1).astype(int)
    for index in range(shards):
        piece = table.slice(bounds[index], bounds[index + 1] - bounds[index])
        write_shard(piece, folder / shard_name(index, shards))
