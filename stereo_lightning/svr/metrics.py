"""The SPEC §6 metric (Euclidean RMSE) as a function and as a scikit-learn scorer, plus the
per-axis figures every report carries."""

from __future__ import annotations

import numpy as np
from sklearn.metrics import make_scorer, r2_score

AXES = ("x", "y", "z")


def euclidean_rmse(y_true, y_pred) -> float:
    """sqrt(mean over samples of the squared Euclidean distance), metres."""
    error = np.asarray(y_pred, dtype=np.float64) - np.asarray(y_true, dtype=np.float64)
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


# Scikit-learn maximises scores: the search ranks by negative RMSE.
rmse_scorer = make_scorer(euclidean_rmse, greater_is_better=False)


def position_metrics(y_true, y_pred) -> dict:
    """Euclidean RMSE and 95th percentile, R² (mean over axes) and per-axis RMSE, MAE, R²."""
    y_true = np.asarray(y_true, dtype=np.float64)
    y_pred = np.asarray(y_pred, dtype=np.float64)
    error = y_pred - y_true
    distance = np.sqrt(np.sum(error**2, axis=1))
    metrics = {
        "rmse": euclidean_rmse(y_true, y_pred),
        "p95": float(np.percentile(distance, 95)),
        "r2": float(r2_score(y_true, y_pred)),
        "count": len(y_true),
    }
    for i, axis in enumerate(AXES):
        metrics[f"rmse_{axis}"] = float(np.sqrt(np.mean(error[:, i] ** 2)))
        metrics[f"mae_{axis}"] = float(np.mean(np.abs(error[:, i])))
        metrics[f"r2_{axis}"] = float(r2_score(y_true[:, i], y_pred[:, i]))
    return metrics
