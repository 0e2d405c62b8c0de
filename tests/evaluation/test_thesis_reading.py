"""The readings of a thesis's "RMSE" and the summed MSE its R² allows."""

import numpy as np
import pytest

from stereo_lightning.evaluation.metrics import position_metrics
from stereo_lightning.evaluation.thesis_reading import (
    consistent,
    r2_range_m2,
    reading_range_m2,
)

SPHERE_VARIANCES = (46.6, 110.0, 30.9)  # this project's sphere plan (make thesis-reading)


def test_each_reading_brackets_the_summed_mse_of_the_errors_that_give_it():
    rng = np.random.default_rng(0)
    true = rng.normal(size=(400, 3)) * np.sqrt(SPHERE_VARIANCES)
    predicted = true + rng.normal(size=(400, 3)) * [0.3, 2.0, 0.5]
    m = position_metrics(predicted, true)
    summed = sum(m[f"rmse_{a}_m"] ** 2 for a in "xyz")
    for reading, rmse in (("euclidean", m["rmse_m"]), ("pooled", m["rmse_pooled_m"]),
                          ("axis_mean", m["rmse_axis_mean_m"])):  # fmt: skip
        low, high = reading_range_m2(rmse, reading)
        assert low - 1e-9 <= summed <= high + 1e-9, reading
    variances = np.var(true, axis=0)
    low, high = r2_range_m2(m["r2"], variances, largest_axis="y")
    assert low - 1e-9 <= summed <= high + 1e-9


def test_the_theses_svr_figures_rule_out_the_euclidean_reading():
    allowed = r2_range_m2(0.9754, SPHERE_VARIANCES)
    assert allowed == pytest.approx((0.0738 * 30.9, 0.0738 * 110.0))
    narrowed = r2_range_m2(0.9754, SPHERE_VARIANCES, largest_axis="y")
    assert narrowed[0] > allowed[0] and narrowed[1] == pytest.approx(allowed[1])
    assert not consistent(1.145, "euclidean", narrowed)
    assert consistent(1.145, "pooled", narrowed) and consistent(1.145, "axis_mean", narrowed)


def test_an_unknown_reading_is_refused():
    with pytest.raises(ValueError, match="unknown reading"):
        reading_range_m2(1.0, "manhattan")
