"""PCA and least squares for wide data (far more HOG features than samples), through the
samples' Gram matrix.

A 640×360 image with 8×8 cells and 3×3 blocks gives 271,674 HOG features; the search fits on at
most a few hundred images. LAPACK's SVD and least-squares drivers on such a 144 × 271,674
matrix took over 100 s here, while the 144 × 144 Gram matrix costs one matrix product and
holds the same information: its eigenvectors are the left singular vectors, its eigenvalues
the squared singular values. Both results equal scikit-learn's (PCA up to the sign of each
component, which no downstream model sees; the tests compare them).
"""

from __future__ import annotations

import numpy as np


def _centred_gram_eigen(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mean (F,), centred X (float64), eigenvalues (desc) and eigenvectors of Xc Xcᵀ."""
    X = np.asarray(X, dtype=np.float64)
    mean = X.mean(axis=0)
    centred = X - mean
    values, vectors = np.linalg.eigh(centred @ centred.T)
    order = np.argsort(values)[::-1]
    return mean, centred, np.clip(values[order], 0.0, None), vectors[:, order]


def kept_rank(values: np.ndarray, shape: tuple[int, int]) -> int:
    """How many singular values pass numpy's lstsq cut-off (eps · max(shape) · the largest)."""
    singular = np.sqrt(values)
    if singular[0] == 0:
        return 0
    return int(np.sum(singular > np.finfo(np.float64).eps * max(shape) * singular[0]))


def pca_component_count(values: np.ndarray, shape: tuple[int, int], variance: float) -> int:
    """The fewest components explaining `variance` of the variance, chosen as scikit-learn's
    PCA chooses them for a fractional n_components; `values` are the centred Gram's
    eigenvalues, descending."""
    rank = kept_rank(values, shape)
    if rank == 0:
        raise ValueError("PCA of constant features")
    ratio = values[:rank] / values[:rank].sum()
    return min(int(np.searchsorted(np.cumsum(ratio), variance, side="right")) + 1, rank)


def pca_fit(X: np.ndarray, variance: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean, components (k, F)) of the fewest components explaining `variance` of X's
    variance (see `pca_component_count`)."""
    mean, centred, values, vectors = _centred_gram_eigen(X)
    k = pca_component_count(values, X.shape, variance)
    # Right singular vectors from left ones: V = Xcᵀ U / s.
    components = (vectors[:, :k].T @ centred) / np.sqrt(values[:k])[:, None]
    return mean, components


def min_norm_least_squares(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(coef (F, T), intercept (T,)) of ordinary least squares with an intercept, the
    minimum-norm solution when features outnumber samples, as LinearRegression finds it."""
    y = np.asarray(y, dtype=np.float64)
    mean, centred, values, vectors = _centred_gram_eigen(X)
    rank = kept_rank(values, X.shape)
    y_mean = y.mean(axis=0)
    # coef = Xcᵀ G⁺ yc with G = Xc Xcᵀ, through G's eigenvectors.
    dual = vectors[:, :rank] @ ((vectors[:, :rank].T @ (y - y_mean)) / values[:rank, None])
    coef = centred.T @ dual
    return coef, y_mean - mean @ coef
