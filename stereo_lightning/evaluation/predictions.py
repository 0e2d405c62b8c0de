"""Prediction files: one Parquet per model, one row per sample.

Columns, as the training CLI's ``predict`` writes them (``stereo_lightning.tasks.callbacks.
PredictionWriter``) and ``python -m stereo_lightning.classical`` too: ``sample_id`` (int64, the
manifest's), ``split``, ``x_pred``, ``y_pred``, ``z_pred`` (the model's estimate of the
receiver's reference point, metres) and ``x_true``, ``y_true``, ``z_true``. An optional
``latency_ms`` column holds the time each prediction took; the report then quotes its median
and 95th percentile. Optional ``roll_pred``, ``pitch_pred``, ``yaw_pred`` with ``roll_true``…
(degrees, docs/reference/data-format.md's convention) add the attitude errors, and ``sigma_x_m``,
``sigma_y_m``, ``sigma_z_m`` (a predicted per-axis standard deviation, metres) the
calibration of that uncertainty. Other columns are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from stereo_lightning.dataset import DatasetError

PREDICTED_COLUMNS = ("x_pred", "y_pred", "z_pred")
TRUE_COLUMNS = ("x_true", "y_true", "z_true")
MANIFEST_LABELS = ("x", "y", "z")
REQUIRED_COLUMNS = ("sample_id", *PREDICTED_COLUMNS, *TRUE_COLUMNS)
LATENCY_COLUMN = "latency_ms"
ATTITUDE_PRED_COLUMNS = ("roll_pred", "pitch_pred", "yaw_pred")
ATTITUDE_TRUE_COLUMNS = ("roll_true", "pitch_true", "yaw_true")
SIGMA_COLUMNS = ("sigma_x_m", "sigma_y_m", "sigma_z_m")
#: Labels pass through float32 caches on their way to a prediction file.
LABEL_TOLERANCE_M = 1e-3
#: No position, σ or angle of a prediction file is anywhere near this (metres or degrees): a
#: value beyond it (1e300) is a broken file, and would overflow every score computed from it.
ABSURD_VALUE = 1e6


@dataclass(frozen=True)
class Predictions:
    label: str
    sample_ids: np.ndarray  # (N,) int64
    predicted: np.ndarray  # (N, 3)
    true: np.ndarray  # (N, 3)
    latency_ms: np.ndarray | None = None  # (N,)
    attitude_pred: np.ndarray | None = None  # (N, 3) degrees
    attitude_true: np.ndarray | None = None  # (N, 3) degrees
    sigma: np.ndarray | None = None  # (N, 3) metres
    split: np.ndarray | None = None  # (N,) the split each row was predicted on, where written


def predictions_table(
    sample_ids, predicted, true, split=None, latency_ms=None, metadata=None, extra=None
) -> pa.Table:
    """The prediction file's table; ``split`` is one name or one per row, ``extra`` maps more
    column names to arrays."""
    predicted = np.asarray(predicted, dtype=float)
    true = np.asarray(true, dtype=float)
    sample_ids = np.asarray(sample_ids, dtype=np.int64)
    columns = {"sample_id": pa.array(sample_ids)}
    if split is not None:
        names = np.broadcast_to(np.asarray(split, dtype=object), sample_ids.shape)
        columns["split"] = pa.array(list(names), type=pa.string())
    for k, name in enumerate(PREDICTED_COLUMNS):
        columns[name] = pa.array(predicted[:, k])
    for k, name in enumerate(TRUE_COLUMNS):
        columns[name] = pa.array(true[:, k])
    if latency_ms is not None:
        columns[LATENCY_COLUMN] = pa.array(np.asarray(latency_ms, dtype=float))
    for name, values in (extra or {}).items():
        columns[name] = pa.array(np.asarray(values))
    table = pa.table(columns)
    if metadata:
        table = table.replace_schema_metadata({k: str(v) for k, v in metadata.items()})
    return table


def read_predictions_table(path: Path) -> pa.Table:
    """A prediction file's table, checked: a Parquet file with the required columns and rows;
    one clear DatasetError otherwise."""
    path = Path(path)
    if path.suffix == ".ckpt":
        raise DatasetError(
            f"{path}: a checkpoint, not predictions; run `python -m stereo_lightning predict` "
            "on it first (`make compare CKPTS=...` does)"
        )
    if not path.is_file():
        raise DatasetError(f"{path}: no such predictions file")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as error:
        raise DatasetError(f"{path}: not a readable Parquet file ({error})") from error
    missing = [name for name in REQUIRED_COLUMNS if name not in table.column_names]
    if missing:
        raise DatasetError(f"{path}: lacks column(s) {', '.join(missing)}")
    if table.num_rows == 0:
        raise DatasetError(f"{path}: no rows")
    return table


def read_predictions(path: Path, label: str) -> Predictions:
    path = Path(path)
    table = read_predictions_table(path)

    def column(name):
        return table.column(name).to_numpy(zero_copy_only=False)

    sample_ids = column("sample_id").astype(np.int64)
    if len(np.unique(sample_ids)) != len(sample_ids):
        raise DatasetError(f"{path}: sample_id has duplicates")
    predicted = np.stack([column(n) for n in PREDICTED_COLUMNS], axis=1).astype(float)
    true = np.stack([column(n) for n in TRUE_COLUMNS], axis=1).astype(float)
    _check_plausible(path, predicted, true, names=("positions",))
    latency = None
    if LATENCY_COLUMN in table.column_names:
        latency = column(LATENCY_COLUMN).astype(float)
    order = np.argsort(sample_ids)

    def optional(names):
        if not all(n in table.column_names for n in names):
            return None
        values = np.stack([column(n) for n in names], axis=1).astype(float)[order]
        _check_plausible(path, values, names=names)
        return values

    sigma = optional(SIGMA_COLUMNS)
    if sigma is not None and not np.all(sigma > 0):
        raise DatasetError(f"{path}: sigma columns must be positive")
    return Predictions(
        label,
        sample_ids[order],
        predicted[order],
        true[order],
        None if latency is None else latency[order],
        optional(ATTITUDE_PRED_COLUMNS),
        optional(ATTITUDE_TRUE_COLUMNS),
        sigma,
        np.asarray(column("split"), dtype=object)[order] if "split" in table.column_names else None,
    )


def _check_plausible(path: Path, *arrays: np.ndarray, names: tuple[str, ...]) -> None:
    what = ", ".join(names)
    for values in arrays:
        if not np.all(np.isfinite(values)):
            raise DatasetError(f"{path}: NaN or infinite values in {what}")
        if np.any(np.abs(values) > ABSURD_VALUE):
            raise DatasetError(
                f"{path}: values in {what} beyond ±{ABSURD_VALUE:g} (one is "
                f"{float(values.flat[np.argmax(np.abs(values))]):g}): not a model's estimates"
            )


def flag_columns(
    path: Path, names: tuple[str, ...], split: str | None = None
) -> dict[str, np.ndarray]:
    """Per-row columns a model adds (SGBM + ICP's ``failed``, ``low_confidence``; the
    hybrid's ``path``), in the sample-id order of ``read_predictions``; with ``split``, only
    the rows predicted on that split (a file may hold several: the validation split too)."""
    table = pq.read_table(path)
    missing = [name for name in names if name not in table.column_names]
    if missing:
        raise DatasetError(f"{path}: lacks column(s) {', '.join(missing)}")
    order = np.argsort(table.column("sample_id").to_numpy())
    if split is not None and "split" in table.column_names:
        names_of_rows = np.asarray(table.column("split").to_pylist(), dtype=object)[order]
        order = order[names_of_rows == split]
    return {name: table.column(name).to_numpy(zero_copy_only=False)[order] for name in names}


def error_distances(path: Path, split: str | None = None) -> np.ndarray:
    """Per-sample Euclidean errors (m) of a prediction file, in sample-id order; with
    ``split``, of the rows predicted on that split only (where the file records splits)."""
    found = read_predictions(path, Path(path).stem)
    order = np.argsort(found.sample_ids)
    if split is not None and found.split is not None:
        order = order[found.split[order] == split]
    return np.linalg.norm(found.predicted[order] - found.true[order], axis=1)


def select_split(
    predictions: Predictions, labels: dict[str, np.ndarray], split: str, source: str
) -> Predictions:
    """The rows of samples that the manifest puts in ``split`` (after check_against_manifest)."""
    in_split = set(labels["sample_id"][labels["split"] == split].tolist())
    keep = np.array([sid in in_split for sid in predictions.sample_ids.tolist()], dtype=bool)
    if not keep.any():
        raise DatasetError(f"{source}: no predictions for split {split!r}")
    _check_covers_split(predictions.sample_ids[keep], labels, split, source)

    def kept(values):
        return None if values is None else values[keep]

    return replace(
        predictions,
        sample_ids=predictions.sample_ids[keep],
        predicted=predictions.predicted[keep],
        true=predictions.true[keep],
        latency_ms=kept(predictions.latency_ms),
        attitude_pred=kept(predictions.attitude_pred),
        attitude_true=kept(predictions.attitude_true),
        sigma=kept(predictions.sigma),
    )


def _check_covers_split(sample_ids: np.ndarray, labels: dict[str, np.ndarray], split: str,
                        source: str) -> None:  # fmt: skip
    """Every sequence of the split predicted (a pair is a sequence of one; a sequence model
    answers on each sequence's last frame): scored on the rest, the split's figures would be
    another subset's."""
    in_split = labels["split"] == split
    sequence_of = dict(zip(labels["sample_id"].tolist(), labels["sequence_id"].tolist(),
                           strict=True))  # fmt: skip
    predicted = {sequence_of[int(sample)] for sample in sample_ids.tolist()}
    wanted = set(labels["sequence_id"][in_split].tolist())
    missing = sorted(wanted - predicted)
    if missing:
        raise DatasetError(
            f"{source}: {len(missing)} of the {len(wanted)} sequences (pairs) of split "
            f"{split!r} have no prediction (first sequence_id {missing[0]}); predict the whole "
            "split"
        )


def check_against_manifest(predictions: Predictions, labels: dict[str, np.ndarray], source: str):
    """Refuse predictions of another dataset: every sample_id must be in the manifest with the
    same true position."""
    ids = labels["sample_id"]
    order = np.argsort(ids)
    where = np.searchsorted(ids[order], predictions.sample_ids)
    where = np.clip(where, 0, len(ids) - 1)
    found = ids[order][where] == predictions.sample_ids
    if not found.all():
        first = predictions.sample_ids[~found][0]
        raise DatasetError(
            f"{source}: {int((~found).sum())} sample_id(s) not in the dataset's manifest "
            f"(first: {first}); predictions of another dataset?"
        )
    manifest_true = np.stack([labels[a][order][where] for a in MANIFEST_LABELS], axis=1)
    worst = np.max(np.abs(manifest_true - predictions.true))
    if worst > LABEL_TOLERANCE_M:
        raise DatasetError(
            f"{source}: true positions differ from the manifest's by up to {worst:.3f} m; "
            "predictions of another dataset?"
        )
