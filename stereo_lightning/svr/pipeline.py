"""The regression pipeline, HOG → optional PCA → regressor, with plain-valued parameters.

Every hyper-parameter is a scalar on a step (`hog__bins`, `reduce__variance`, `model__C`, …),
so a grid candidate is a small dict that serialises to JSON and can be excluded by value.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, TransformerMixin
from sklearn.decomposition import PCA
from sklearn.linear_model import LinearRegression
from sklearn.multioutput import MultiOutputRegressor
from sklearn.pipeline import Pipeline
from sklearn.svm import SVR

from stereo_lightning.svr.bank import BankedHogPca
from stereo_lightning.svr.hog import GRAY, hog_features
from stereo_lightning.svr.wide import min_norm_least_squares, pca_fit

SVR_FAMILY, LINEAR_FAMILY = "svr", "linear"
FAMILIES = (SVR_FAMILY, LINEAR_FAMILY)
KERNELS = ("rbf", "linear")


class HogFeatures(TransformerMixin, BaseEstimator):
    """(N, H, W, 3) uint8 images → (N, F) float32 HOG features (L2-Hys blocks)."""

    def __init__(self, colour=GRAY, cell_size=8, bins=9, cells_per_block=3):
        self.colour = colour
        self.cell_size = cell_size
        self.bins = bins
        self.cells_per_block = cells_per_block

    def fit(self, X, y=None):
        return self

    def transform(self, X):
        return hog_features(X, self.colour, self.cell_size, self.bins, self.cells_per_block)


class OptionalPca(TransformerMixin, BaseEstimator):
    """PCA keeping the smallest number of components that explain `variance` of the training
    features; `variance=None` passes the features through (the thesis's "no PCA" models)."""

    def __init__(self, variance=None):
        self.variance = variance

    def fit(self, X, y=None):
        self.mean_ = self.components_ = None
        if self.variance is None:
            return self
        if X.shape[0] < X.shape[1]:
            self.mean_, self.components_ = pca_fit(X, self.variance)
        else:  # "full" is the solver that accepts a fraction of variance for n_components
            pca = PCA(n_components=self.variance, svd_solver="full").fit(X)
            self.mean_, self.components_ = pca.mean_, pca.components_
        return self

    def transform(self, X):
        if self.components_ is None:
            return X
        return (np.asarray(X, dtype=np.float64) - self.mean_) @ self.components_.T


class PositionRegressor(RegressorMixin, BaseEstimator):
    """x, y, z from features: one SVR per axis (SVR is single-output) or one linear regression.
    `kernel` and `C` apply to the SVR family only."""

    def __init__(self, family=SVR_FAMILY, kernel="rbf", C=1.0):
        self.family = family
        self.kernel = kernel
        self.C = C

    def fit(self, X, y):
        if self.family == LINEAR_FAMILY:
            self.model_ = _WideLinearRegression() if X.shape[0] < X.shape[1] else LinearRegression()
        elif self.family == SVR_FAMILY:
            self.model_ = MultiOutputRegressor(SVR(kernel=self.kernel, C=self.C))
        else:
            raise ValueError(f"family must be one of {FAMILIES}, not {self.family!r}")
        self.model_.fit(X, y)
        return self

    def predict(self, X):
        return self.model_.predict(X)


class _WideLinearRegression:
    """LinearRegression's minimum-norm solution, computed through the Gram matrix."""

    def fit(self, X, y):
        self.coef_, self.intercept_ = min_norm_least_squares(X, y)
        return self

    def predict(self, X):
        return np.asarray(X, dtype=np.float64) @ self.coef_ + self.intercept_


def build_pipeline(params: dict) -> Pipeline:
    """The image pipeline of one grid candidate (parameters as `Grid.candidates` gives them)."""
    steps = [("hog", HogFeatures()), ("reduce", OptionalPca()), ("model", PositionRegressor())]
    return Pipeline(steps).set_params(**params)


def to_search_params(params: dict) -> dict:
    """A candidate's parameters for `build_search_pipeline`, whose first step does HOG + PCA."""
    renamed = {}
    for name, value in params.items():
        if name == "reduce__variance":
            renamed["features__variance"] = value
        elif name.startswith("hog__"):
            renamed["features__" + name.removeprefix("hog__")] = value
        else:
            renamed[name] = value
    return renamed


def from_search_params(params: dict) -> dict:
    """The inverse of `to_search_params`."""
    renamed = {}
    for name, value in params.items():
        if name == "features__variance":
            renamed["reduce__variance"] = value
        elif name.startswith("features__"):
            renamed["hog__" + name.removeprefix("features__")] = value
        else:
            renamed[name] = value
    return renamed


def build_search_pipeline(params: dict, bank_dir: str) -> Pipeline:
    """The same candidate on a feature bank: inputs are bank row numbers, and HOG + PCA are
    look-ups in the bank (equal to the image pipeline's, up to the sign of each component)."""
    steps = [("features", BankedHogPca(bank_dir=bank_dir)), ("model", PositionRegressor())]
    return Pipeline(steps).set_params(**to_search_params(params))
