"""estimator.calibrate: the live finish's bias, σ temperatures and averaging weights fitted on
its own answers (synthetic answers with a known bias and known noise)."""

import numpy as np
import pytest

from stereo_lightning.classical.bias import AxisBias
from stereo_lightning.estimator.calibrate import (
    LiveAnswers,
    bias_off,
    fit_live_calibration,
    live_scores,
)

HYBRID_NOISE = np.array([0.04, 0.02, 0.02])  # m, per axis
LEARNED_NOISE = np.array([0.08, 0.02, 0.03])


def answers(seed: int, n: int = 4000) -> LiveAnswers:
    """ICP answers 90 % of the pairs with a bias of 1 % of x plus 2 cm in x; its reported σ
    is half its noise, the key points' a third of theirs; the two errors are independent."""
    rng = np.random.default_rng(seed)
    true = np.c_[rng.uniform(12, 20, n), rng.uniform(-3, 3, n), rng.uniform(-2, 2, n)]
    icp = rng.random(n) < 0.9
    position = true + rng.normal(0, 1, (n, 3)) * HYBRID_NOISE
    position[icp, 0] += 0.01 * position[icp, 0] + 0.02
    learned = true + rng.normal(0, 1, (n, 3)) * LEARNED_NOISE
    sigma = np.tile(HYBRID_NOISE / 2, (n, 1))
    return LiveAnswers(position, sigma, icp, learned, np.tile(LEARNED_NOISE / 3, (n, 1)), true,
                       rng.uniform(20, 30, n))  # fmt: skip


def test_the_bias_weights_and_temperatures_are_the_live_answers_own():
    calibration = fit_live_calibration(answers(0))
    fresh = answers(1)
    corrected = bias_off(fresh, AxisBias.from_dict(calibration["icp_bias"]))
    error = (corrected - fresh.true)[fresh.icp]
    assert np.abs(error.mean(axis=0)).max() < 0.003  # the 1 % and the 2 cm are gone
    np.testing.assert_allclose(error.std(axis=0), HYBRID_NOISE, rtol=0.1)
    averaging = calibration["averaging"]
    assert averaging["method"] == "inverse-variance"
    hybrid_temperature, learned_temperature = averaging["temperatures"]
    assert hybrid_temperature == pytest.approx([2.0, 2.0, 2.0], rel=0.1)  # σ half the noise
    assert learned_temperature == pytest.approx([3.0, 3.0, 3.0], rel=0.1)  # a third of it
    assert calibration["sigma_temperature"] == pytest.approx([2.0, 2.0, 2.0], rel=0.1)
    assert averaging["sigma_temperature"] == pytest.approx([1.0, 1.0, 1.0], rel=0.1)
    assert calibration["fitted_on"] == {"path": "live", "pairs": 4000}


def test_a_fresh_draw_is_scored_as_the_estimator_answers_it():
    calibration = fit_live_calibration(answers(0))
    scores = live_scores(answers(1, 1000), calibration)
    hybrid, mean = scores["hybrid"], scores["averaged"]
    assert mean["rmse_m"] < hybrid["rmse_m"] < 0.06  # the bias is off, the average sharper
    for row in (hybrid, mean):
        assert 0.6 <= row["coverage_1sigma"] <= 0.76 and 0.9 <= row["coverage_2sigma"] <= 0.98
        low, high = row["rmse_interval_m"]
        assert low < row["rmse_m"] < high and row["count"] == 1000
    assert scores["icp_share"] == pytest.approx(0.9, abs=0.03)
    assert 20 < hybrid["latency_median_ms"] < hybrid["latency_p95_ms"] < 30
