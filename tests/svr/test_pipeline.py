"""The SVR pipeline's parts (svr.pipeline, svr.wide): PCA, least squares, target scaling."""

from __future__ import annotations

import numpy as np
from sklearn.compose import TransformedTargetRegressor
from sklearn.decomposition import PCA
from sklearn.linear_model import LinearRegression
from sklearn.multioutput import MultiOutputRegressor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR

from stereo_lightning.evaluation.metrics import euclidean_rmse
from stereo_lightning.svr.pipeline import (
    OptionalPca,
    PositionRegressor,
)


def test_wide_pca_and_least_squares_equal_scikit_learn():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(30, 400)) * np.linspace(5, 0.1, 400)
    y, new = rng.normal(size=(30, 3)), rng.normal(size=(6, 400))
    for variance in (0.5, 0.9):
        ours, theirs = OptionalPca(variance).fit(X), PCA(variance, svd_solver="full").fit(X)
        assert ours.components_.shape == theirs.components_.shape
        np.testing.assert_allclose(
            np.abs(ours.transform(new)), np.abs(theirs.transform(new)), atol=1e-9
        )
    ours = PositionRegressor(family="linear").fit(X, y)
    np.testing.assert_allclose(
        ours.predict(new), LinearRegression().fit(X, y).predict(new), atol=1e-9
    )
    np.testing.assert_allclose(ours.predict(X), y, atol=1e-9)  # wide: it interpolates


def test_target_scaling_keeps_predictions_in_metres():
    # Labels in the sphere set's ranges (x 20-44 m, y ±20 m, z ±12 m) on HOG-like features.
    rng = np.random.default_rng(6)
    labels = np.column_stack(
        [rng.uniform(20, 44, 80), rng.uniform(-20, 20, 80), rng.uniform(-12, 12, 80)]
    )
    features = np.tanh(labels @ rng.normal(size=(3, 12)) / 30) * 0.2 + rng.normal(0, 1e-3, (80, 12))
    train, new = slice(0, 60), slice(60, 80)
    tight = dict(C=10.0, tol=1e-10)  # libsvm's stopping point moves with rounding otherwise
    for kernel in ("rbf", "linear"):
        ours = PositionRegressor("svr", kernel, **tight).fit(features[train], labels[train])
        predicted = ours.predict(features[new])
        # In metres, near the truth: far better than predicting the mean of each axis.
        assert euclidean_rmse(labels[new], predicted) < 0.5 * euclidean_rmse(
            labels[new], np.broadcast_to(labels[train].mean(axis=0), predicted.shape)
        )
        # The same model in centimetres predicts 100x: C and epsilon see standardised targets.
        in_cm = PositionRegressor("svr", kernel, **tight).fit(features[train], 100 * labels[train])
        np.testing.assert_allclose(in_cm.predict(features[new]), 100 * predicted, rtol=1e-9)
        # scikit-learn's own target scaler and gamma="scale", on the centred features.
        centred = features - features[train].mean(axis=0)
        scale = np.sqrt(np.mean(np.sum(centred[train] ** 2, axis=1)))
        inputs = centred if kernel == "rbf" else centred / scale
        reference = TransformedTargetRegressor(
            MultiOutputRegressor(SVR(kernel=kernel, gamma="scale", **tight)),
            transformer=StandardScaler(),
        ).fit(inputs[train], labels[train])
        np.testing.assert_allclose(predicted, reference.predict(inputs[new]), atol=1e-9)


def test_libsvm_iterations_are_bounded_and_a_capped_fit_still_predicts():
    # libsvm can cycle at the optimum of a rank-deficient kernel without meeting tol; the
    # bound stops it, and the fit says which axes it stopped.
    rng = np.random.default_rng(8)
    features = rng.normal(size=(40, 4))
    labels = features @ rng.normal(size=(4, 3)) * 10 + 30
    free = PositionRegressor("svr", "linear", C=30.0).fit(features, labels)
    capped = PositionRegressor("svr", "linear", C=30.0, max_iter=3).fit(features, labels)
    assert not any(free.capped_) and all(capped.capped_)
    assert np.all(np.isfinite(capped.predict(features)))
