"""Bootstrap intervals (stereo_lightning/evaluation/bootstrap.py)."""

import numpy as np
import pytest

from stereo_lightning.evaluation.bootstrap import interval, ratio_interval, rmse


def test_the_interval_holds_the_figure_and_narrows_with_more_samples():
    rng = np.random.default_rng(1)
    small, large = rng.exponential(1.0, 50), rng.exponential(1.0, 2000)
    low_s, high_s = interval(small)
    low_l, high_l = interval(large)
    assert low_s <= rmse(small) <= high_s and low_l <= rmse(large) <= high_l
    assert high_l - low_l < (high_s - low_s) / 3
    # The true RMSE of an exponential(1) is sqrt(2): the large sample's interval holds it.
    assert low_l < np.sqrt(2) < high_l


def test_a_ratio_of_a_model_with_itself_is_one_when_paired_and_spread_when_not():
    errors = np.random.default_rng(2).exponential(1.0, 200)
    assert ratio_interval(errors, errors, paired=True) == pytest.approx((1.0, 1.0))
    low, high = ratio_interval(errors, errors, paired=False)
    assert low < 1.0 < high
    twice = ratio_interval(2 * errors, errors, "median", paired=True)
    assert twice == pytest.approx((2.0, 2.0))
