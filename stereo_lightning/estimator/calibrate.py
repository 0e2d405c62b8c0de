"""The live estimator's own calibration, fitted on a set's validation pairs as it answers them.

The batch hybrid (`make keypoints`) matches the whole image and refines ICP on up to 2,000
points; the live path (``estimator.LiveSettings``) matches the start's window, every n-th row
where a near receiver would overrun its budget, and refines on 400 points for 10 iterations.
Its answers are not the batch hybrid's: on the reproduction's 640 × 360 test pairs a sixth of
them fall back to the key points (a thinned window holds fewer than the cloud's confident
points), and the batch fits (ICP's bias, σ's temperature, the averaging weights) leave the live
σ covering too little. So ``scripts/ship_estimator.py --live DATA`` runs the estimator over
DATA's validation split and fits every one of them on its own answers there
(``fit_live_calibration``), then scores the test split as the estimator answers it
(``live_scores``). numpy only beyond the estimator.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from stereo_lightning.classical.bias import ICP_PATHS, AxisBias, fit_bias
from stereo_lightning.evaluation.bootstrap import interval
from stereo_lightning.evaluation.calibration import coverage, fit_temperature
from stereo_lightning.machine.blas_threads import one_blas_thread
from stereo_lightning.tracking.fusion import fit_fusion, fuse

TEMPERATURE_METHOD = "coverage-per-axis"  # as make keypoints fits its own (pipelines.scored)


@dataclass(frozen=True)
class LiveAnswers:
    """The live hybrid's answers on a split's pairs, with ICP's bias left on: ``position``
    (N, 3), its raw ``sigma`` (N, 3), ``icp`` (N,) where ICP's fit answered, the key points'
    own ``learned_position`` and ``learned_sigma``, the ``true`` positions and each pair's
    ``latency_ms``."""

    position: np.ndarray
    sigma: np.ndarray
    icp: np.ndarray
    learned_position: np.ndarray
    learned_sigma: np.ndarray
    true: np.ndarray
    latency_ms: np.ndarray

    def __len__(self) -> int:
        return len(self.true)


def live_answers(estimator, data, split: str, limit: int | None = None) -> LiveAnswers:
    """The estimator's hybrid (``Estimator.hybrid``) on ``split`` of the dataset ``data``,
    pair by pair as it runs live, with its ICP bias correction suspended for the time (the
    bias is what is being fitted)."""
    from stereo_lightning.dataset import DatasetError
    from stereo_lightning.estimator.cli import dataset_rgb

    hybrid = estimator.hybrid
    if hybrid is None:
        raise ValueError("the estimator has no finish to calibrate (finish none)")
    columns = ["split", "left_path", "right_path", "x", "y", "z"]
    rows = [r for r in data.manifest(columns).to_pylist() if r["split"] == split][:limit]
    if not rows:
        raise DatasetError(f"{data.root}: split {split!r} is empty")
    kept, hybrid.bias = hybrid.bias, None
    found = []
    try:
        with one_blas_thread():
            for row in rows:
                left, right = (dataset_rgb(data, row[k]) for k in ("left_path", "right_path"))
                found.append(hybrid(left, right))
    finally:
        hybrid.bias = kept

    def stacked(key):
        return np.array([np.asarray(f[key], dtype=float) for f in found])

    return LiveAnswers(
        stacked("position"), stacked("sigma_m"),
        np.array([f["path"] in ICP_PATHS for f in found]),
        stacked("learned_position"), stacked("learned_sigma_m"),
        np.array([[r["x"], r["y"], r["z"]] for r in rows], dtype=float),
        np.array([f["timings_ms"]["total_ms"] for f in found], dtype=float),
    )  # fmt: skip


def bias_off(answers: LiveAnswers, bias: AxisBias) -> np.ndarray:
    """The answers' positions with ``bias`` taken off where ICP answered (as the live
    estimator does)."""
    position = answers.position.copy()
    position[answers.icp] = bias.correct(position[answers.icp])
    return position


def fit_live_calibration(answers: LiveAnswers) -> dict:
    """A finish's calibration (``Estimator.finish_calibration``'s keys) fitted on the live
    answers of validation pairs: ICP's bias on the pairs ICP answered, then the hybrid's σ
    temperature, the key points' own (the average weighs the two by their calibrated
    variances, ``tracking.fusion``) and the average's σ temperature (one per axis, 68.3 %
    coverage, as ``make keypoints`` fits them on its files)."""
    bias = fit_bias(answers.position[answers.icp], answers.true[answers.icp])
    position = bias_off(answers, bias)
    fitted = fit_fusion(position - answers.true, answers.sigma,
                        answers.learned_position - answers.true, answers.learned_sigma,
                        "inverse-variance")  # fmt: skip
    mean, sigma = fuse(fitted, position, answers.learned_position, answers.sigma,
                       answers.learned_sigma)  # fmt: skip
    return {
        "sigma_temperature": _temperature(position - answers.true, answers.sigma),
        "icp_bias": json.loads(bias.to_json()),
        "averaging": {**fitted, "sigma_temperature": _temperature(mean - answers.true, sigma)},
        "fitted_on": {"path": "live", "pairs": len(answers)},
    }


def live_scores(answers: LiveAnswers, calibration: dict) -> dict[str, dict]:
    """The live estimator's figures on ``answers`` (a test split's) under ``calibration``:
    for the hybrid alone and averaged with the key points, the count, RMSE, median and p95
    (m, with 90 % bootstrap intervals), σ's 1σ / 2σ coverage per axis, and the pairs'
    latency (median and p95 ms)."""
    bias = calibration["icp_bias"]
    position = bias_off(answers, AxisBias.from_dict(bias))
    averaging = calibration["averaging"]
    mean, mean_sigma = fuse(averaging, position, answers.learned_position, answers.sigma,
                            answers.learned_sigma)  # fmt: skip
    latency = {"latency_median_ms": float(np.median(answers.latency_ms)),
               "latency_p95_ms": float(np.quantile(answers.latency_ms, 0.95))}  # fmt: skip
    return {
        "hybrid": {**_figures(position - answers.true,
                              answers.sigma * calibration["sigma_temperature"]), **latency},
        "averaged": {**_figures(mean - answers.true,
                                mean_sigma * averaging["sigma_temperature"]), **latency},
        "icp_share": float(np.mean(answers.icp)),
    }  # fmt: skip


def _temperature(residual: np.ndarray, sigma: np.ndarray) -> list[float]:
    return [float(t) for t in fit_temperature(residual, sigma, TEMPERATURE_METHOD)]


def _figures(residual: np.ndarray, sigma: np.ndarray) -> dict:
    distance = np.linalg.norm(residual, axis=1)
    return {
        "count": len(distance),
        "rmse_m": float(np.sqrt(np.mean(distance**2))),
        "median_m": float(np.median(distance)),
        "p95_m": float(np.quantile(distance, 0.95)),
        "rmse_interval_m": list(interval(distance, "rmse")),
        "median_interval_m": list(interval(distance, "median")),
        "coverage_1sigma": coverage(residual, sigma, 1.0),
        "coverage_2sigma": coverage(residual, sigma, 2.0),
    }
