"""The regression pipeline, HOG → optional PCA → regressor, with plain-valued parameters.

Every hyper-parameter is a scalar on a step (`hog__bins`, `reduce__variance`, `model__C`, …),
so a grid candidate is a small dict that serialises to JSON and can be excluded by value.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, TransformerMixin
from sklearn.decomposition import PCA
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LinearRegression
from sklearn.pipeline import Pipeline
from sklearn.svm import SVR

from stereo_lightning.svr.bank import BankedHogPca, HogParameters
from stereo_lightning.svr.hog import hog_features
from stereo_lightning.svr.wide import min_norm_least_squares, pca_fit

SVR_FAMILY, LINEAR_FAMILY = "svr", "linear"
FAMILIES = (SVR_FAMILY, LINEAR_FAMILY)
KERNELS = ("rbf", "linear")


class HogFeatures(TransformerMixin, HogParameters):
    """(N, H, W, 3) uint8 images → (N, F) float32 HOG features (L2-Hys blocks)."""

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
    `kernel`, `C`, `epsilon`, `tol` (libsvm's stopping tolerance, scikit-learn's default) and
    `max_iter` apply to the SVR family only.

    `max_iter` (default: the larger of 100,000 and 1,000 per sample) bounds libsvm's
    iterations: on some rank-deficient kernels (e.g. 16 samples with 6 PCA components, linear
    kernel, C = 30) its solver reaches the optimum and then cycles without meeting `tol`, for
    ten minutes and more; converging fits of the sphere sets took at most 75,000 iterations
    for 144 samples. `capped_` tells which axes hit the bound.

    The SVRs see standardised inputs and targets, and predictions come back in metres:
    - each target axis is standardised (mean 0, standard deviation 1), so `epsilon` (default
      0.1) and `C` mean the same on every axis and for any unit (on raw metres libsvm
      needed up to six times more iterations, linear kernel and C = 30, 144 samples);
    - features are centred and divided by the root mean squared norm of the centred training
      rows. For the RBF kernel this equals scikit-learn's ``gamma="scale"`` on centred features
      (the tests compare them); the linear kernel gets the same unit scale.
    Both kernels are computed once per fit and passed to libsvm precomputed (one n × n matrix
    for the three axes), and only the support vectors of any axis are kept to predict.
    """

    def __init__(
        self, family=SVR_FAMILY, kernel="rbf", C=1.0, epsilon=0.1, tol=1e-3, max_iter=None
    ):
        self.family = family
        self.kernel = kernel
        self.C = C
        self.epsilon = epsilon
        self.tol = tol
        self.max_iter = max_iter

    def fit(self, X, y):
        if self.family == LINEAR_FAMILY:
            if X.shape[0] < X.shape[1]:
                self.model_ = LinearMap(*min_norm_least_squares(X, y))
            else:
                fitted = LinearRegression().fit(X, y)
                self.model_ = LinearMap(np.atleast_2d(fitted.coef_).T, fitted.intercept_)
            return self
        if self.family != SVR_FAMILY:
            raise ValueError(f"family must be one of {FAMILIES}, not {self.family!r}")
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, not {self.kernel!r}")
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64).reshape(len(X), -1)
        self.target_mean_ = y.mean(axis=0)
        spread = y.std(axis=0)
        self.target_scale_ = np.where(spread > 0, spread, 1.0)
        targets = (y - self.target_mean_) / self.target_scale_
        self.feature_mean_ = X.mean(axis=0)
        rows = X - self.feature_mean_
        norm = float(np.sqrt(np.mean(np.sum(rows**2, axis=1))))
        self.feature_scale_ = norm if norm > 0 else 1.0
        rows /= self.feature_scale_
        kernel = _kernel(self.kernel, rows, rows)
        limit = self.max_iter or max(100_000, 1_000 * len(rows))
        settings = dict(C=self.C, epsilon=self.epsilon, tol=self.tol, max_iter=limit)
        with warnings.catch_warnings():  # a capped fit is reported in capped_, not per fit
            warnings.simplefilter("ignore", ConvergenceWarning)
            axes = [
                SVR(kernel="precomputed", **settings).fit(kernel, targets[:, i])
                for i in range(targets.shape[1])
            ]
        self.capped_ = [bool(svr.n_iter_ >= limit) for svr in axes]
        support = np.unique(np.concatenate([svr.support_ for svr in axes]))
        self.support_rows_ = rows[support]
        self.dual_coef_ = np.zeros((len(support), len(axes)))
        for i, svr in enumerate(axes):
            self.dual_coef_[np.searchsorted(support, svr.support_), i] = svr.dual_coef_[0]
        self.intercept_ = np.array([svr.intercept_[0] for svr in axes])
        return self

    def predict(self, X):
        if self.family == LINEAR_FAMILY:
            return self.model_.predict(X)
        rows = (np.asarray(X, dtype=np.float64) - self.feature_mean_) / self.feature_scale_
        standardised = _kernel(self.kernel, rows, self.support_rows_) @ self.dual_coef_
        return (standardised + self.intercept_) * self.target_scale_ + self.target_mean_


def _kernel(kind: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Linear or RBF (gamma 1) kernel between the rows of a and b, scaled features."""
    inner = a @ b.T
    if kind == "linear":
        return inner
    squared = np.sum(a**2, axis=1)[:, None] + np.sum(b**2, axis=1)[None, :] - 2 * inner
    return np.exp(-np.maximum(squared, 0.0))


class LinearMap:
    """A fitted least-squares model as its arrays: features (N, F) @ coef (F, T) + intercept;
    the minimum-norm solution (through the Gram matrix) where features outnumber samples."""

    def __init__(self, coef: np.ndarray, intercept: np.ndarray):
        self.coef_, self.intercept_ = np.asarray(coef), np.asarray(intercept)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return self.coef_, self.intercept_

    def predict(self, X):
        return np.asarray(X, dtype=np.float64) @ self.coef_ + self.intercept_


def build_pipeline(params: dict) -> Pipeline:
    """The image pipeline of one grid candidate (parameters as `Grid.candidates` gives them)."""
    steps = [("hog", HogFeatures()), ("reduce", OptionalPca()), ("model", PositionRegressor())]
    return Pipeline(steps).set_params(**params)


def _renamed(params: dict, variance: tuple[str, str], prefix: tuple[str, str]) -> dict:
    """``params`` with the PCA step's variance and the HOG step's prefix renamed (old, new)."""
    renamed = {}
    for name, value in params.items():
        if name == variance[0]:
            renamed[variance[1]] = value
        elif name.startswith(prefix[0]):
            renamed[prefix[1] + name.removeprefix(prefix[0])] = value
        else:
            renamed[name] = value
    return renamed


def to_search_params(params: dict) -> dict:
    """A candidate's parameters for `build_search_pipeline`, whose first step does HOG + PCA."""
    return _renamed(params, ("reduce__variance", "features__variance"), ("hog__", "features__"))


def from_search_params(params: dict) -> dict:
    """The inverse of `to_search_params`."""
    return _renamed(params, ("features__variance", "reduce__variance"), ("features__", "hog__"))


def build_search_pipeline(params: dict, bank_dir: str) -> Pipeline:
    """The same candidate on a feature bank: inputs are bank row numbers, and HOG + PCA are
    look-ups in the bank (equal to the image pipeline's, up to the sign of each component;
    without PCA, compact coordinates that give the same kernels and least squares)."""
    features = BankedHogPca(bank_dir=bank_dir, compact=True)
    steps = [("features", features), ("model", PositionRegressor())]
    return Pipeline(steps).set_params(**to_search_params(params))
