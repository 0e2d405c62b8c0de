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


def test_a_curve_of_known_slope_has_it_inside_its_interval():
    from stereo_lightning.evaluation.bootstrap import curve_interval, power_law

    rng = np.random.default_rng(3)
    base = rng.exponential(1.0, 400)
    sizes = [200, 800, 3200]
    distances = [base * (n / 200) ** -0.5 for n in sizes]  # the same pairs, scaled: b = −0.5
    b, a = power_law(sizes, [rmse(d) for d in distances])
    assert b == pytest.approx(-0.5)
    found = curve_interval(sizes, distances, target_m=0.1)
    low, high = found["exponent"]
    assert low == pytest.approx(-0.5) and high == pytest.approx(-0.5)  # every draw: b = −0.5
    reach = (0.1 / a) ** (1 / b)
    assert found["size_at_target"][0] <= reach * (1 + 1e-6)
    noisy = [rng.exponential(1.0, 400) * (n / 200) ** -0.5 for n in sizes]
    low, high = curve_interval(sizes, noisy, 0.1)["exponent"]
    assert low < high


def test_a_nearly_flat_draw_never_reaches_the_target_instead_of_overflowing():
    from stereo_lightning.evaluation.bootstrap import curve_interval, reach

    assert reach(2.0, -1e-4, 0.0836) == np.inf and reach(2.0, 0.1, 0.0836) == np.inf
    assert reach(1.0, -0.5, 0.1) == pytest.approx(100.0)
    rng = np.random.default_rng(0)
    flat = [rng.normal(0, 1, (8, 3)) for _ in range(3)]  # three sizes, no trend: b near 0
    distances = [np.linalg.norm(d, axis=1) for d in flat]
    found = curve_interval([1, 4, 16], distances, target_m=0.0836)
    assert found["size_at_target"][1] == np.inf
