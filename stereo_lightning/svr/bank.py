"""A feature bank: the HOG features of every search image, once per HOG setting, on disk.

The grid search fits thousands of pipelines, but HOG has only 36 settings and is a function of
the image alone, so every setting is computed once per image before the search, with the Gram
matrix X Xᵀ of its features. The search's inputs are then row numbers into the bank
(`BankedHogPca`); worker processes read it through memory maps instead of receiving copies.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from numpy.lib.format import open_memmap
from sklearn.base import BaseEstimator, TransformerMixin

from stereo_lightning.svr.hog import GRAY, check_images, image_hog
from stereo_lightning.svr.wide import kept_rank, pca_component_count


@dataclass(frozen=True)
class HogSetting:
    colour: str
    cell_size: int
    bins: int
    cells_per_block: int

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.cell_size, self.bins, self.cells_per_block)

    @property
    def file_name(self) -> str:
        return f"{self.colour}-cell{self.cell_size}-bins{self.bins}-block{self.cells_per_block}.npy"


def bank_path(bank_dir: str | Path, setting: HogSetting) -> Path:
    return Path(bank_dir) / setting.file_name


def gram_path(bank_dir: str | Path, setting: HogSetting) -> Path:
    return Path(bank_dir) / f"gram-{setting.file_name}"


def _write_gram(bank_dir: Path, setting: HogSetting, chunk: int = 64) -> None:
    """X Xᵀ (N, N) in float64 of the setting's features, read in row chunks."""
    features = np.load(bank_path(bank_dir, setting), mmap_mode="r")
    gram = np.empty((len(features), len(features)))
    for a in range(0, len(features), chunk):
        block = np.asarray(features[a : a + chunk], dtype=np.float64)
        for b in range(0, a + chunk, chunk):
            other = block if b == a else np.asarray(features[b : b + chunk], dtype=np.float64)
            product = block @ other.T
            gram[a : a + len(block), b : b + len(other)] = product
            gram[b : b + len(other), a : a + len(block)] = product.T
    np.save(gram_path(bank_dir, setting), gram)


def _fill_rows(images, start, stop, bank_dir, settings) -> None:
    """Worker: HOG of images[start:stop] for every setting, written into the bank's rows."""
    banks = {s: open_memmap(bank_path(bank_dir, s), mode="r+") for s in settings}
    for colour in sorted({s.colour for s in settings}):
        mine = [s for s in settings if s.colour == colour]
        keys = [s.key for s in mine]
        for row in range(start, stop):
            features = image_hog(images[row], colour, keys)
            for setting, key in zip(mine, keys, strict=True):
                banks[setting][row] = features[key]
    for bank in banks.values():
        bank.flush()


def build_bank(
    images: np.ndarray, bank_dir: Path, settings: list[HogSetting], n_jobs: int = 1
) -> None:
    """Write one (N, F) float32 .npy per setting under bank_dir."""
    check_images(images)
    bank_dir.mkdir(parents=True, exist_ok=True)
    for setting in settings:
        width = len(image_hog(images[0], setting.colour, [setting.key])[setting.key])
        shape = (len(images), width)
        path = bank_path(bank_dir, setting)
        open_memmap(path, mode="w+", dtype=np.float32, shape=shape).flush()
    bounds = np.linspace(0, len(images), max(1, n_jobs) * 4 + 1).astype(int)
    chunks = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
    Parallel(n_jobs=n_jobs)(
        delayed(_fill_rows)(images, a, b, bank_dir, settings) for a, b in chunks
    )
    Parallel(n_jobs=n_jobs)(delayed(_write_gram)(bank_dir, s) for s in settings)


class HogParameters(BaseEstimator):
    """A pipeline step's four HOG parameters (one `HogSetting`) as scikit-learn parameters."""

    def __init__(self, colour=GRAY, cell_size=8, bins=9, cells_per_block=3):
        self.colour = colour
        self.cell_size = cell_size
        self.bins = bins
        self.cells_per_block = cells_per_block

    def _setting(self) -> HogSetting:
        return HogSetting(self.colour, self.cell_size, self.bins, self.cells_per_block)


class BankedHogPca(TransformerMixin, HogParameters):
    """HOG then PCA by look-up, equal to `HogFeatures` → `OptionalPca` on the images of the rows
    in X (a column of bank row numbers), up to the sign of each component.

    With a fraction of variance, PCA runs on the bank's Gram matrix of the training rows (the
    dual form): the eigenvectors of the centred Gram are the left singular vectors of the
    centred features, so the projections need no pass over the (up to 271,674) features.
    Without one (`variance=None`) it returns the raw features, or with `compact` their
    coordinates in the span of the centred training rows plus one more, the norm of what lies
    outside it (zero for the training rows): at most n numbers a row that give every inner
    product and distance between a training row and any row exactly, which is all a kernel
    model or least squares fitted on those training rows ever uses.

    The search fits the same (setting, variance, training rows) once per model candidate and
    fold, so the eigen-decomposition is kept per process (`_DECOMPOSITIONS`).
    """

    def __init__(
        self,
        bank_dir="",
        colour=GRAY,
        cell_size=8,
        bins=9,
        cells_per_block=3,
        variance=None,
        compact=False,
    ):
        super().__init__(colour, cell_size, bins, cells_per_block)
        self.bank_dir = bank_dir
        self.variance = variance
        self.compact = compact

    def _features(self) -> np.ndarray:
        return np.load(bank_path(self.bank_dir, self._setting()), mmap_mode="r")

    def _gram(self) -> np.ndarray:
        return np.load(gram_path(self.bank_dir, self._setting()), mmap_mode="r")

    def fit(self, X, y=None):
        if self.variance is None and not self.compact:
            return self
        self.train_rows_ = _rows(X)
        path = gram_path(self.bank_dir, self._setting())
        stat = path.stat()  # a rebuilt bank at the same path must not hit the cache
        key = (str(path), stat.st_mtime_ns, stat.st_size, self.variance, self.train_rows_.tobytes())
        fitted = _DECOMPOSITIONS.get(key)
        if fitted is None:
            fitted = self._decompose()
            _DECOMPOSITIONS.put(key, fitted)
        self.column_means_, self.total_mean_, self.projection_ = fitted
        return self

    def _decompose(self) -> tuple[np.ndarray, float, np.ndarray]:
        kernel = np.asarray(self._gram()[np.ix_(self.train_rows_, self.train_rows_)])
        column_means, total_mean = kernel.mean(axis=0), float(kernel.mean())
        centred = _centre(kernel, column_means, total_mean)
        values, vectors = np.linalg.eigh(centred)
        order = np.argsort(values)[::-1]
        values, vectors = np.clip(values[order], 0.0, None), vectors[:, order]
        shape = (len(kernel), self._features().shape[1])
        if self.variance is None:
            k = kept_rank(values, shape)
        else:
            k = pca_component_count(values, shape, self.variance)
        # Projections of the training rows are U·s; of any row, centred kernel row · U / s.
        return column_means, total_mean, vectors[:, :k] / np.sqrt(values[:k])[None, :]

    def transform(self, X):
        rows = _rows(X)
        if self.variance is None and not self.compact:
            return np.asarray(self._features()[rows])
        gram = self._gram()
        cross = np.asarray(gram[np.ix_(rows, self.train_rows_)])
        coordinates = _centre(cross, self.column_means_, self.total_mean_) @ self.projection_
        if self.variance is not None:
            return coordinates
        # ‖x − μ‖² from the Gram: x·x − 2 mean_i x·x_i + mean_ij x_i·x_j.
        squared_norm = gram[rows, rows] - 2 * cross.mean(axis=1) + self.total_mean_
        outside = np.maximum(squared_norm - np.sum(coordinates**2, axis=1), 0.0)
        # Training rows lie in the span: their rounding residue would be a feature of noise.
        outside[np.isin(rows, self.train_rows_)] = 0.0
        return np.column_stack([coordinates, np.sqrt(outside)])


def _centre(kernel: np.ndarray, column_means: np.ndarray, total_mean: float) -> np.ndarray:
    """(x − μ)·(x_i − μ) from x·x_i, μ being the mean of the training rows."""
    row_means = kernel.mean(axis=1, keepdims=True)
    return kernel - row_means - column_means[None, :] + total_mean


class _LastUsed:
    """A small least-recently-used map (the search's candidates of one HOG setting and PCA
    fraction come one after the other, five folds each)."""

    def __init__(self, size: int):
        self.size = size
        self._items: OrderedDict = OrderedDict()

    def get(self, key):
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        return None

    def put(self, key, value) -> None:
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)


_DECOMPOSITIONS = _LastUsed(64)


def _rows(X) -> np.ndarray:
    return np.asarray(X, dtype=np.int64).reshape(-1)
