"""The manifest schema: the contract between the renderer and every consumer.

One Parquet file per shard under ``<dataset>/manifest/``; one row per rendered frame. Paths are
relative to the dataset root. The dataset's name is stored in the schema metadata, so a reader
can refuse a manifest of another dataset.
"""

from __future__ import annotations

import re
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.errors import InputError

MANIFEST_DIR = "manifest"
CARD_NAME = "dataset.json"

# Split names. Single-frame datasets use all four; sequences use train/val/test; the sphere
# set uses train/holdout/test (holdout feeds the over-fit rule of the SVR search).
TRAIN, VAL, VAL_OFFLINE, TEST, HOLDOUT = "train", "val", "val_offline", "test", "holdout"
SPLITS = (TRAIN, VAL, VAL_OFFLINE, TEST, HOLDOUT)

SCHEMA = pa.schema(
    [
        ("sample_id", pa.int64()),  # unique per frame: sequence_id * frames + frame_index
        ("sequence_id", pa.int64()),  # == sample_id for single-frame datasets
        ("frame_index", pa.int16()),
        ("time", pa.float64()),  # seconds since the sequence's first frame
        ("x", pa.float64()),  # label: receiver reference point (or sphere centre), metres
        ("y", pa.float64()),
        ("z", pa.float64()),
        ("roll", pa.float64()),  # degrees, rotational noise applied to the subject
        ("pitch", pa.float64()),
        ("yaw", pa.float64()),
        ("split", pa.string()),
        ("left_path", pa.string()),
        ("right_path", pa.string()),
        ("left_depth_path", pa.string()),  # null unless depth was rendered
        ("right_depth_path", pa.string()),
        ("left_mask_path", pa.string()),  # null unless masks were rendered
        ("right_mask_path", pa.string()),
        ("degradations", pa.list_(pa.string())),  # e.g. ["ground", "boom", "rotation"]
        # The true right camera against the nominal rig (studio/rig_error.py); 0, 0, 0, 1 for
        # a perfect rig. Manifests written before these columns existed read as perfect.
        ("right_roll_error_deg", pa.float64()),
        ("right_pitch_error_deg", pa.float64()),
        ("right_yaw_error_deg", pa.float64()),
        ("baseline_scale", pa.float64()),
        # Each sequence's ground, sun and sky (studio/scene_draws.py): the texture
        # ("procedural:<seed>" or a file), its slide (m) and turn (degrees), the ground's depth
        # below the rig (m), the sun's elevation and azimuth (degrees) and strength, and the
        # sky's linear RGB. Null in manifests written before these columns existed: the card's
        # fixed values then hold for every frame.
        ("ground_texture", pa.string()),
        ("ground_offset_x_m", pa.float64()),
        ("ground_offset_y_m", pa.float64()),
        ("ground_rotation_deg", pa.float64()),
        ("ground_depth_m", pa.float64()),
        ("sun_elevation_deg", pa.float64()),
        ("sun_azimuth_deg", pa.float64()),
        ("sun_strength", pa.float64()),
        ("sky_red", pa.float64()),
        ("sky_green", pa.float64()),
        ("sky_blue", pa.float64()),
        # The procedural receiver family of the sequence (studio/receivers.py: a10, fighter,
        # transport); null for a sphere or a user's model, and in older manifests.
        ("receiver_family", pa.string()),
    ]
)
# Columns added after datasets were rendered without them: what an older manifest reads as.
OPTIONAL_DEFAULTS = {
    "right_roll_error_deg": 0.0,
    "right_pitch_error_deg": 0.0,
    "right_yaw_error_deg": 0.0,
    "baseline_scale": 1.0,
    **dict.fromkeys(
        ["ground_texture", "ground_offset_x_m", "ground_offset_y_m", "ground_rotation_deg",
         "ground_depth_m", "sun_elevation_deg", "sun_azimuth_deg", "sun_strength", "sky_red",
         "sky_green", "sky_blue", "receiver_family"]
    ),
}  # fmt: skip

LABEL_COLUMNS = ("x", "y", "z")
ATTITUDE_COLUMNS = ("roll", "pitch", "yaw")  # degrees; R = Rz(yaw) Ry(pitch) Rx(roll)
DATASET_KEY = b"stereo_lightning.dataset"


class ManifestError(InputError):
    """A manifest that cannot be used: missing, of another dataset, or lacking columns."""


def schema_for(dataset_name: str) -> pa.Schema:
    return SCHEMA.with_metadata({DATASET_KEY: dataset_name.encode()})


def write_shard(table: pa.Table, path: Path) -> None:
    """Write atomically: a reader (or a resumed run) never sees a half-written shard."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(table, path)


def shard_name(index: int, count: int) -> str:
    return f"shard-{index:05d}-of-{count:05d}.parquet"


SHARD_FILE = re.compile(r"^shard-(\d{5})-of-(\d{5})\.parquet$")  # what shard_name writes


def read_manifest(root: Path, dataset_name: str | None = None, columns=None) -> pa.Table:
    """All shards of the dataset at ``root`` as one table, sorted by sample_id."""
    folder = Path(root) / MANIFEST_DIR
    files = sorted(folder.glob("shard-*.parquet")) if folder.is_dir() else []
    if not files:
        if not Path(root).exists():  # the commonest case: a dataset not rendered yet
            raise ManifestError(
                f"no manifest shards in {folder}: {root} does not exist (render it first, "
                f"make render DATASET={Path(root).name})"
            )
        raise ManifestError(f"no manifest shards in {folder}")
    try:
        schema = pq.read_schema(files[0])
    except (pa.ArrowInvalid, OSError) as error:
        raise ManifestError(f"{files[0]}: unreadable manifest shard ({error})") from None
    wanted = list(columns or SCHEMA.names)
    missing = [n for n in wanted if n not in schema.names and n not in OPTIONAL_DEFAULTS]
    if missing:
        raise ManifestError(f"{files[0]}: manifest lacks column(s) {', '.join(missing)}")
    found = (schema.metadata or {}).get(DATASET_KEY, b"").decode()
    if dataset_name is not None and found != dataset_name:
        raise ManifestError(f"{folder} holds dataset {found!r}, not {dataset_name!r}")
    # Asked for nothing in particular: every stored column (a degraded copy's extras too).
    stored = schema.names if columns is None else [n for n in wanted if n in schema.names]
    stored = stored if "sample_id" in stored else [*stored, "sample_id"]  # the sort key
    try:
        table = ds.dataset([str(f) for f in files], format="parquet").to_table(columns=stored)
    except (pa.ArrowInvalid, OSError) as error:
        raise ManifestError(
            f"{folder}: a manifest shard is truncated or unreadable ({error})"
        ) from None
    for name in wanted:
        if name not in stored:
            kind = SCHEMA.field(name).type
            value = pa.array([OPTIONAL_DEFAULTS[name]] * table.num_rows, kind)
            table = table.append_column(name, value)
    extras = [n for n in stored if n not in wanted] if columns is None else []
    return table.sort_by("sample_id").select(wanted + extras)


def manifest_dataset_name(root: Path) -> str | None:
    """The dataset name recorded in the first shard, or None if there is no readable manifest
    (a shard cut short by a kill is rewritten from the plan when its render is resumed)."""
    files = sorted((Path(root) / MANIFEST_DIR).glob("shard-*.parquet"))
    if not files:
        return None
    try:
        schema = pq.read_schema(files[0])
    except (pa.ArrowInvalid, OSError):
        return None
    return (schema.metadata or {}).get(DATASET_KEY, b"").decode()


def shard_is_current(path: Path, table: pa.Table) -> bool:
    """Whether the shard file at ``path`` already holds exactly ``table`` (its rows and the
    dataset name): a complete dataset's resume then writes nothing."""
    try:
        existing = pq.read_table(path)
    except (FileNotFoundError, pa.ArrowInvalid, OSError):
        return False
    return existing.equals(table) and existing.schema.metadata == table.schema.metadata
