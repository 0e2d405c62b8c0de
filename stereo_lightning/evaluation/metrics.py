"""Position-error metrics from arrays: docs/thesis.md §6 numbers, plus range bands and disparity
pixels.

Everything here is numpy over (N, 3) arrays of predicted and true positions (x, y, z in metres,
world frame: +X is depth away from the cameras), so the same code scores a learned model, the SVR
(its search's scorer and its report) and the classical baseline; no torch, no scikit-learn. The
training's per-epoch numbers are the torchmetrics twins in `stereo_lightning.tasks.metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from stereo_lightning.errors import InputError  # a ValueError: callers that catch it still do

AXES = ("x", "y", "z")
#: The issue's bands; the last edge covers the 12–50 m sets. Samples outside every band are
#: counted in the overall numbers only.
DEFAULT_BAND_EDGES_M = (12.0, 20.0, 30.0, 50.0)
PERCENTILE = 95.0


def _as_positions(array, name: str) -> np.ndarray:
    positions = np.asarray(array, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise InputError(
            f"{name}: expected an (N, 3) array of x, y, z, got shape {positions.shape}"
        )
    if not np.all(np.isfinite(positions)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return positions


def euclidean_rmse(predicted, true) -> float:
    """sqrt(mean over samples of the squared Euclidean distance ‖p − t‖²) in metres
    (docs/thesis.md §6).

    Symmetric in its arguments, so it also serves as a scikit-learn score function
    ``(y_true, y_pred)``; unchecked (a search scores many folds), see `position_metrics`.
    """
    error = np.asarray(predicted, dtype=float) - np.asarray(true, dtype=float)
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def position_metrics(predicted, true) -> dict[str, float]:
    """RMSE of the Euclidean error (the thesis's metric), its per-axis parts, MAE, R² and p95.

    - ``rmse_m`` = sqrt(mean ‖p − t‖²); ``rmse_x_m``… = sqrt(mean (p_x − t_x)²), so
      rmse² = rmse_x² + rmse_y² + rmse_z².
    - ``mae_m`` = mean |p_a − t_a| over samples and the three axes (torchmetrics'
      MeanAbsoluteError, what the training logs as ``mae``); ``mae_x_m``… per axis;
      ``mean_distance_m`` = mean ‖p − t‖.
    - ``r2`` = mean over axes of 1 − SS_res/SS_tot (scikit-learn's ``uniform_average``, what
      the thesis's SVR reports); ``r2_x``… per axis; NaN for an axis whose truth is constant.
    - ``rmse_pooled_m`` = sqrt(mean over samples *and axes* of (p_a − t_a)²) = rmse / √3:
      what Keras's RootMeanSquaredError and sqrt of scikit-learn's mean_squared_error give on
      a three-column target; ``rmse_axis_mean_m`` = the mean of the three per-axis RMSEs
      (scikit-learn's RMSE scorer). The per-coordinate readings of a thesis's "RMSE"
      (docs/thesis.md §6).
    - ``median_m`` = median of ‖p − t‖ and ``p95_m`` its 95th percentile (linear
      interpolation, numpy's default): beside the RMSE they tell a few failures by metres
      (a high RMSE over a low median) from an error every sample shares.
    """
    predicted = _as_positions(predicted, "predicted")
    true = _as_positions(true, "true")
    if predicted.shape != true.shape:
        raise InputError(f"predicted has shape {predicted.shape}, true {true.shape}")
    if len(true) == 0:
        raise InputError("no samples to score")
    residual = predicted - true
    distance = np.linalg.norm(residual, axis=1)
    metrics = {
        "count": len(true),
        "rmse_m": euclidean_rmse(predicted, true),
        "mae_m": float(np.mean(np.abs(residual))),
        "mean_distance_m": float(np.mean(distance)),
        "median_m": float(np.median(distance)),
        "p95_m": float(np.percentile(distance, PERCENTILE)),
        "max_m": float(np.max(distance)),
    }
    r2_per_axis = []
    for k, axis in enumerate(AXES):
        metrics[f"rmse_{axis}_m"] = float(np.sqrt(np.mean(residual[:, k] ** 2)))
        metrics[f"mae_{axis}_m"] = float(np.mean(np.abs(residual[:, k])))
        metrics[f"bias_{axis}_m"] = float(np.mean(residual[:, k]))
        total = np.sum((true[:, k] - true[:, k].mean()) ** 2)
        r2 = 1.0 - np.sum(residual[:, k] ** 2) / total if total > 0 else float("nan")
        metrics[f"r2_{axis}"] = float(r2)
        r2_per_axis.append(r2)
    metrics["rmse_pooled_m"] = float(np.sqrt(np.mean(residual**2)))
    metrics["rmse_axis_mean_m"] = float(np.mean([metrics[f"rmse_{a}_m"] for a in AXES]))
    finite = [r for r in r2_per_axis if np.isfinite(r)]
    metrics["r2"] = float(np.mean(finite)) if finite else float("nan")
    return metrics


def disparity_error_px(depth_error_m, depth_m, focal_px: float, baseline_m: float) -> np.ndarray:
    """The disparity error, in pixels, that a depth error dZ at depth Z amounts to on this rig.

    Disparity d = f·B/Z, so |∂d/∂Z| = f·B/Z² and a depth error dZ is f·B·dZ/Z² pixels: the
    yardstick that says whether an error is sub-pixel stereo or gross (docs/thesis.md §1: one
    pixel is 45 cm at 12 m, 7.8 m at 50 m at 320 px). Depth is the world X coordinate (the
    cameras look along +X, no toe-in).
    """
    if focal_px <= 0 or baseline_m <= 0:
        raise ValueError("focal length and baseline must be positive")
    depth = np.asarray(depth_m, dtype=float)
    if np.any(depth <= 0):
        raise ValueError("depths must be positive (in front of the cameras)")
    return focal_px * baseline_m * np.asarray(depth_error_m, dtype=float) / depth**2


@dataclass(frozen=True)
class Band:
    low_m: float
    high_m: float

    @property
    def label(self) -> str:
        return f"{self.low_m:g}–{self.high_m:g} m"

    def contains(self, depth_m: np.ndarray) -> np.ndarray:
        # Half-open [low, high) except the last band, which band_metrics closes at its top.
        return (depth_m >= self.low_m) & (depth_m < self.high_m)


def bands_from_edges(edges: Sequence[float]) -> tuple[Band, ...]:
    edges = [float(e) for e in edges]
    if len(edges) < 2 or any(b <= a for a, b in pairwise(edges)):
        raise InputError(f"band edges must be at least two increasing depths, got {edges}")
    return tuple(Band(a, b) for a, b in pairwise(edges))


def band_metrics(
    predicted,
    true,
    edges: Sequence[float] = DEFAULT_BAND_EDGES_M,
    focal_px: float | None = None,
    baseline_m: float | None = None,
) -> list[dict]:
    """The metrics of each range band of the true depth (x), empty bands included (count 0).

    Bands are [low, high) with the last one closed, so 20.0 m falls in 20–30 and 50.0 m in
    30–50. With the rig's focal length (pixels) and baseline the depth error of every sample is
    also converted to disparity pixels at that sample's own depth; the band reports the RMSE,
    mean absolute value and p95 of those pixel errors, and the size of one pixel of disparity at
    the band's low and high edges (the depth resolution, Z²/(f·B)).
    """
    predicted = _as_positions(predicted, "predicted")
    true = _as_positions(true, "true")
    depth = true[:, 0]
    bands = bands_from_edges(edges)
    rows = []
    for i, band in enumerate(bands):
        inside = band.contains(depth)
        if i == len(bands) - 1:
            inside |= depth == band.high_m
        row = {"band": band.label, "low_m": band.low_m, "high_m": band.high_m}
        if inside.any():
            row.update(position_metrics(predicted[inside], true[inside]))
        else:
            row["count"] = 0
        if focal_px is not None and baseline_m is not None:
            row["pixel_m_at_low"] = band.low_m**2 / (focal_px * baseline_m)
            row["pixel_m_at_high"] = band.high_m**2 / (focal_px * baseline_m)
            if inside.any():
                pixels = np.abs(
                    disparity_error_px(
                        predicted[inside, 0] - depth[inside], depth[inside], focal_px, baseline_m
                    )
                )
                row["disparity_rmse_px"] = float(np.sqrt(np.mean(pixels**2)))
                row["disparity_mae_px"] = float(np.mean(pixels))
                row["disparity_p95_px"] = float(np.percentile(pixels, PERCENTILE))
        rows.append(row)
    return rows
