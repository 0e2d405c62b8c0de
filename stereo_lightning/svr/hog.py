"""Histograms of oriented gradients, vectorised, equal to `skimage.feature.hog` (L2-Hys).

`skimage.feature.hog` normalises its blocks in a Python loop: about 150 ms for one 640×360 image
with 8×8 cells, which makes the 36 HOG settings of the docs/thesis.md §5 grid cost many minutes for
a few hundred images. This module computes the same features with numpy (the tests compare it with
skimage for every cell size, bin count and block size of the grid, grey and colour), and shares
the gradient and the cell histograms between the settings that differ only in block size.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

GRAY, RGB = "gray", "rgb"
COLOURS = (GRAY, RGB)
# ITU-R BT.601 luma, kept in float: rounding to uint8 first would quantise the gradients.
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114])
_EPS = 1e-5  # skimage's epsilon in the block normalisation


def check_images(images: np.ndarray) -> None:
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(
            f"expected uint8 images of shape (N, H, W, 3), got {images.dtype} {images.shape}"
        )


def _gradients(image: np.ndarray, colour: str) -> tuple[np.ndarray, np.ndarray]:
    """Central differences along rows and columns (zero on the border), as skimage computes
    them; in colour each pixel keeps the gradient of the channel with the largest magnitude."""
    channels = image.astype(np.float64)
    if colour == GRAY:
        channels = (channels @ LUMA_WEIGHTS)[..., None]
    g_row = np.zeros_like(channels)
    g_col = np.zeros_like(channels)
    g_row[1:-1] = channels[2:] - channels[:-2]
    g_col[:, 1:-1] = channels[:, 2:] - channels[:, :-2]
    if channels.shape[-1] == 1:
        return g_row[..., 0], g_col[..., 0]
    strongest = np.hypot(g_row, g_col).argmax(axis=-1)[..., None]
    return (
        np.take_along_axis(g_row, strongest, -1)[..., 0],
        np.take_along_axis(g_col, strongest, -1)[..., 0],
    )


def _cell_histograms(
    magnitude: np.ndarray, orientation: np.ndarray, cell: int, bins: int
) -> np.ndarray:
    """(cells_down, cells_across, bins): the mean gradient magnitude per orientation bin.
    Pixels beyond the last whole cell are ignored, as in skimage."""
    rows, cols = magnitude.shape[0] // cell, magnitude.shape[1] // cell
    magnitude = magnitude[: rows * cell, : cols * cell]
    orientation = orientation[: rows * cell, : cols * cell]
    bin_index = np.minimum((orientation / (180.0 / bins)).astype(np.int64), bins - 1)
    cell_row = np.arange(rows * cell) // cell
    cell_col = np.arange(cols * cell) // cell
    flat = ((cell_row[:, None] * cols + cell_col[None, :]) * bins + bin_index).ravel()
    sums = np.bincount(flat, weights=magnitude.ravel(), minlength=rows * cols * bins)
    return sums.reshape(rows, cols, bins) / (cell * cell)


def _normalised_blocks(histograms: np.ndarray, block: int) -> np.ndarray:
    """L2-Hys over every block of block×block cells, flattened in skimage's order
    (block row, block column, cell row, cell column, bin)."""
    rows, cols, _ = histograms.shape
    if rows < block or cols < block:
        raise ValueError(f"{rows}×{cols} cells are fewer than one block of {block}×{block}")
    windows = np.lib.stride_tricks.sliding_window_view(histograms, (block, block), axis=(0, 1))
    blocks = windows.transpose(0, 1, 3, 4, 2)  # window axes come last; skimage puts bins last
    axes = (2, 3, 4)
    out = blocks / np.sqrt((blocks**2).sum(axis=axes, keepdims=True) + _EPS**2)
    out = np.minimum(out, 0.2)
    out = out / np.sqrt((out**2).sum(axis=axes, keepdims=True) + _EPS**2)
    return out.ravel()


def image_hog(
    image: np.ndarray, colour: str, settings: Iterable[tuple[int, int, int]]
) -> dict[tuple[int, int, int], np.ndarray]:
    """HOG features of one (H, W, 3) uint8 image for several (cell, bins, block) settings;
    the gradient is computed once and the cell histograms once per (cell, bins)."""
    if colour not in COLOURS:
        raise ValueError(f"colour must be one of {COLOURS}, not {colour!r}")
    g_row, g_col = _gradients(image, colour)
    magnitude = np.hypot(g_row, g_col)
    orientation = np.rad2deg(np.arctan2(g_row, g_col)) % 180.0
    histograms: dict[tuple[int, int], np.ndarray] = {}
    features = {}
    for cell, bins, block in settings:
        if (cell, bins) not in histograms:
            histograms[cell, bins] = _cell_histograms(magnitude, orientation, cell, bins)
        features[cell, bins, block] = _normalised_blocks(histograms[cell, bins], block)
    return features


def hog_features(images: np.ndarray, colour: str, cell: int, bins: int, block: int) -> np.ndarray:
    """(N, F) float32 HOG features of (N, H, W, 3) uint8 images."""
    check_images(images)
    setting = (cell, bins, block)
    rows = [image_hog(image, colour, [setting])[setting] for image in images]
    return np.stack(rows).astype(np.float32)
