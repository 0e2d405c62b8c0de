"""What prediction files score, as the jobs' reports tabulate it: a model's row with its
bootstrap intervals, position metrics over some of a split's samples grouped by receiver family,
and a learning curve's power law."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from stereo_lightning.dataset import Dataset
from stereo_lightning.evaluation.bootstrap import interval
from stereo_lightning.evaluation.metrics import DEFAULT_BAND_EDGES_M, position_metrics
from stereo_lightning.evaluation.predictions import error_distances, read_predictions


def rows_by_label(report: dict) -> dict[str, dict]:
    """An evaluate report's model rows, each by the label it was given."""
    return {entry["label"]: entry for entry in report["models"]}


def summary(entry: dict, predictions: Path) -> dict:
    """One model's row of an evaluate report, with bootstrap intervals over its test pairs."""
    overall = entry["overall"]
    keys = ("count", "rmse_m", "median_m", "p95_m", "rmse_x_m", "rmse_y_m", "rmse_z_m")
    errors = error_distances(predictions, "test")  # a file may hold the validation split too
    return {
        **{key: overall.get(key) for key in keys},
        "predictions": str(predictions),
        "rmse_interval_m": list(interval(errors, "rmse")),
        "median_interval_m": list(interval(errors, "median")),
    }


def band_scores(predictions: Path, edges=DEFAULT_BAND_EDGES_M, split: str = "test") -> list[dict]:
    """Per range band of the true depth ([low, high), the last closed): the count, RMSE and
    median of the split's errors, and the median of each error over its own range (the
    issue's "within 1 % of the range"); bands no sample falls in are left out."""
    found = read_predictions(predictions, predictions.stem)
    keep = (
        np.ones(len(found.sample_ids), dtype=bool) if found.split is None else found.split == split
    )
    errors = np.linalg.norm(found.predicted[keep] - found.true[keep], axis=1)
    depth = found.true[keep, 0]
    rows = []
    for k, (low, high) in enumerate(itertools.pairwise(edges)):
        inside = (depth >= low) & ((depth < high) | ((k == len(edges) - 2) & (depth == high)))
        if not inside.any():
            continue
        band = errors[inside]
        rows.append({
            "band": f"{low:g}-{high:g}", "count": int(inside.sum()),
            "rmse_m": float(np.sqrt(np.mean(band**2))), "median_m": float(np.median(band)),
            "median_fraction_of_range": float(np.median(band / depth[inside])),
        })  # fmt: skip
    return rows


def scores(predictions: Path, split: str, samples: set[int] | None) -> dict:
    """Position metrics of one predictions file over the split (and the samples kept)."""
    found = read_predictions(predictions, predictions.stem)
    keep = np.ones(len(found.sample_ids), dtype=bool)
    if found.split is not None:
        keep &= found.split == split
    if samples is not None:
        keep &= np.isin(found.sample_ids, sorted(samples))
    return position_metrics(found.predicted[keep], found.true[keep])


def samples_by_family(data: Path, samples: set[int]) -> dict[str, set[int]]:
    """The given samples of a set by receiver family, sorted by name (rows without one left
    out): one group per family where the set mixes them."""
    families = Dataset(data).manifest(["sample_id", "receiver_family"]).to_pydict()
    by_family: dict[str, set[int]] = {}
    for sample, name in zip(families["sample_id"], families["receiver_family"], strict=True):
        if sample in samples and name is not None:
            by_family.setdefault(name, set()).add(sample)
    return dict(sorted(by_family.items()))


def fit_learning_curve(points: list[tuple[int, float]], target_m: float) -> dict:
    """Least-squares line through (log n, log RMSE): RMSE ≈ a·n^b. Returns the exponent b,
    the prefactor a and the train-set size at which the line reaches ``target_m``."""
    n = np.array([p[0] for p in points], dtype=float)
    rmse = np.array([p[1] for p in points], dtype=float)
    if len(points) < 2 or len(set(n.tolist())) < 2:
        return {"exponent": None, "prefactor_m": None, "size_at_target": None}
    slope, intercept = np.polyfit(np.log(n), np.log(rmse), 1)
    size = math.exp((math.log(target_m) - intercept) / slope) if slope < 0 else None
    return {
        "exponent": float(slope),
        "prefactor_m": float(math.exp(intercept)),
        "size_at_target": size,
        "target_m": target_m,
    }
