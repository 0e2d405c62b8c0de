"""The halving search (svr.search): its resources and its scorer."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import BaseEstimator, RegressorMixin

from stereo_lightning.svr.search import halving_min_resources, rmse_scorer


def test_halving_starts_small_enough_that_the_last_round_uses_all_samples():
    # 183 train samples (229 - 2 x 10 %), the full grid: rounds of 20, 60 and 180 samples.
    assert halving_min_resources(183, 1296, 3) == 20
    # Few candidates: they, not the samples, limit the rounds.
    assert halving_min_resources(183, 3, 3) == 61


def test_the_search_without_callback_contexts_equals_scikit_learns():
    # The search drops scikit-learn 1.9's per-fit callback contexts (their pickling grew with
    # the square of the fits); it must still choose and score as HalvingGridSearchCV does.
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import KFold

    from stereo_lightning.svr import search

    rng = np.random.default_rng(7)
    X = rng.normal(size=(90, 5))
    y = X @ rng.normal(size=5) + rng.normal(0, 0.5, 90)
    grid = {"alpha": [0.01, 0.1, 1.0, 10.0, 100.0, 1000.0], "fit_intercept": [True, False]}
    results = []
    for kind in (search._HalvingGridSearch, search.HalvingGridSearchCV):
        found = kind(
            Ridge(),
            grid,
            factor=2,
            cv=KFold(5, shuffle=True, random_state=0),
            random_state=0,
            n_jobs=2,
        ).fit(X, y)
        results.append(found)
    ours, theirs = results
    assert ours.best_params_ == theirs.best_params_
    assert ours.cv_results_["params"] == theirs.cv_results_["params"]
    np.testing.assert_array_equal(
        ours.cv_results_["mean_test_score"], theirs.cv_results_["mean_test_score"]
    )


def test_the_search_scores_by_the_negative_euclidean_rmse():
    # The scorer is docs/thesis.md §6's RMSE, negated (tests/evaluation/test_evaluation.py
    # checks its numbers).
    class Known(RegressorMixin, BaseEstimator):
        def predict(self, rows):
            return np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])

    assert rmse_scorer(Known(), np.zeros((2, 1)), np.zeros((2, 3))) == pytest.approx(
        -np.sqrt(25 / 2)
    )
