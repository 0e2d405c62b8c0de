"""Attitude as the datasets record it, and the errors between attitudes (numpy only).

The convention is the studio's (docs/reference/data-format.md): (roll, pitch, yaw) in degrees,
R = Rz(yaw) · Ry(pitch) · Rx(roll), body → world; ``stereo_lightning.studio.aircraft`` builds
the same matrix for rendering. The error between two attitudes is the geodesic angle of
R_pred · R_trueᵀ, in degrees: the single turn that takes one onto the other, independent of
the Euler convention and of the 360° wrap of each angle. Per-angle errors are wrapped into
(−180°, 180°].
"""

from __future__ import annotations

import numpy as np

ANGLES = ("roll", "pitch", "yaw")


def euler_to_matrix(angles_deg) -> np.ndarray:
    """(..., 3) roll, pitch, yaw in degrees → (..., 3, 3) rotation matrices."""
    roll, pitch, yaw = np.moveaxis(np.radians(np.asarray(angles_deg, dtype=np.float64)), -1, 0)
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))  # fmt: skip
    matrix = np.empty((*np.shape(roll), 3, 3))
    matrix[..., 0, 0] = cy * cp
    matrix[..., 0, 1] = cy * sp * sr - sy * cr
    matrix[..., 0, 2] = cy * sp * cr + sy * sr
    matrix[..., 1, 0] = sy * cp
    matrix[..., 1, 1] = sy * sp * sr + cy * cr
    matrix[..., 1, 2] = sy * sp * cr - cy * sr
    matrix[..., 2, 0] = -sp
    matrix[..., 2, 1] = cp * sr
    matrix[..., 2, 2] = cp * cr
    return matrix


def matrix_to_euler(matrix) -> np.ndarray:
    """(..., 3, 3) → (..., 3) roll, pitch, yaw in degrees, pitch in [−90°, 90°]; at gimbal
    lock (|pitch| = 90°) roll is set to 0 and yaw carries the turn."""
    m = np.asarray(matrix, dtype=np.float64)
    pitch = np.arcsin(np.clip(-m[..., 2, 0], -1.0, 1.0))
    locked = np.abs(m[..., 2, 0]) > 1 - 1e-9
    roll = np.where(locked, 0.0, np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    yaw = np.where(
        locked, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), np.arctan2(m[..., 1, 0], m[..., 0, 0])
    )
    return np.degrees(np.stack([roll, pitch, yaw], axis=-1))


def geodesic_deg(predicted, true) -> np.ndarray:
    """Angle in degrees of the turn between two sets of rotation matrices, (..., 3, 3) each."""
    relative = np.asarray(predicted) @ np.swapaxes(np.asarray(true), -1, -2)
    cosine = (np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def wrap_deg(angle) -> np.ndarray:
    """Into (−180°, 180°]."""
    return 180.0 - np.mod(180.0 - np.asarray(angle, dtype=np.float64), 360.0)


PERCENTILE = 95


def rotation_metrics(predicted_deg, true_deg) -> dict[str, float]:
    """Geodesic error (RMSE, mean, median, p95) and per-angle RMSE and p95 of |error|, all in
    degrees, for (N, 3) roll/pitch/yaw arrays."""
    predicted = np.asarray(predicted_deg, dtype=np.float64).reshape(-1, 3)
    true = np.asarray(true_deg, dtype=np.float64).reshape(-1, 3)
    if predicted.shape != true.shape or len(true) == 0:
        raise ValueError(f"predicted {predicted.shape} and true {true.shape} attitudes differ")
    angle = geodesic_deg(euler_to_matrix(predicted), euler_to_matrix(true))
    metrics = {
        "rotation_rmse_deg": float(np.sqrt(np.mean(angle**2))),
        "rotation_mean_deg": float(np.mean(angle)),
        "rotation_median_deg": float(np.median(angle)),
        "rotation_p95_deg": float(np.percentile(angle, PERCENTILE)),
    }
    error = wrap_deg(predicted - true)
    for k, name in enumerate(ANGLES):
        metrics[f"{name}_rmse_deg"] = float(np.sqrt(np.mean(error[:, k] ** 2)))
        metrics[f"{name}_p95_deg"] = float(np.percentile(np.abs(error[:, k]), PERCENTILE))
    return metrics
