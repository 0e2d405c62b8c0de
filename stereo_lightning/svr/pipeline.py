"""The regression pipeline, HOG → optional PCA → regressor, with plain-valued parameters.

Every hyper-parameter is a scalar on a step (`hog__bins`, `reduce__variance`, `model__C`, …),
so a grid candidate is a small dict that serialises to JSON and can be excluded by value.
"""

from __future__ import annotations

from sklearn.base import BaseEstimator, RegressorMixin, TransformerMixin
from sklearn.decomposition import PCA
from sklearn.linear_model import LinearRegression
from sklearn.multioutput import MultiOutputRegressor
from sklearn.pipeline import Pipeline
from sklearn.svm import SVR

from stereo_lightning.svr.bank import BankedHog
from stereo_lightning.svr.hog import GRAY, hog_features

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
        self.fit_transform(X)
        return self

    def fit_transform(self, X, y=None):
        if self.variance is None:
            self.pca_ = None
            return X
        # "full" is the solver that accepts a fraction of variance for n_components.
        self.pca_ = PCA(n_components=self.variance, svd_solver="full")
        return self.pca_.fit_transform(X)

    def transform(self, X):
        return X if self.pca_ is None else self.pca_.transform(X)


class PositionRegressor(RegressorMixin, BaseEstimator):
    """x, y, z from features: one SVR per axis (SVR is single-output) or one linear regression.
    `kernel` and `C` apply to the SVR family only."""

    def __init__(self, family=SVR_FAMILY, kernel="rbf", C=1.0):
        self.family = family
        self.kernel = kernel
        self.C = C

    def fit(self, X, y):
        if self.family == LINEAR_FAMILY:
            self.model_ = LinearRegression()
        elif self.family == SVR_FAMILY:
            self.model_ = MultiOutputRegressor(SVR(kernel=self.kernel, C=self.C))
        else:
            raise ValueError(f"family must be one of {FAMILIES}, not {self.family!r}")
        self.model_.fit(X, y)
        return self

    def predict(self, X):
        return self.model_.predict(X)


def build_pipeline(params: dict, bank_dir: str | None = None) -> Pipeline:
    """The pipeline of one grid candidate; on a feature bank when bank_dir is given (inputs are
    bank row numbers), else on images."""
    hog = BankedHog(bank_dir=bank_dir) if bank_dir is not None else HogFeatures()
    pipeline = Pipeline([("hog", hog), ("reduce", OptionalPca()), ("model", PositionRegressor())])
    return pipeline.set_params(**params)
