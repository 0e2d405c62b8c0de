"""A feature bank: the HOG features of every search image, once per HOG setting, on disk.

The grid search fits thousands of pipelines, but HOG has only 36 settings and is a function of
the image alone, so every setting is computed once per image before the search. The search's
inputs are then row numbers into the bank (`BankedHog`), and worker processes read the
features through memory maps instead of receiving copies.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from numpy.lib.format import open_memmap
from sklearn.base import BaseEstimator, TransformerMixin

from stereo_lightning.svr.hog import GRAY, check_images, image_hog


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


class BankedHog(TransformerMixin, BaseEstimator):
    """HOG by look-up: X is a column of bank row numbers; the output equals `HogFeatures` on
    the images of those rows."""

    def __init__(self, bank_dir="", colour=GRAY, cell_size=8, bins=9, cells_per_block=3):
        self.bank_dir = bank_dir
        self.colour = colour
        self.cell_size = cell_size
        self.bins = bins
        self.cells_per_block = cells_per_block

    def fit(self, X, y=None):
        return self

    def transform(self, X):
        setting = HogSetting(self.colour, self.cell_size, self.bins, self.cells_per_block)
        path = bank_path(self.bank_dir, setting)
        if not os.path.exists(path):
            raise FileNotFoundError(f"no feature bank for {setting} at {path}")
        rows = np.asarray(X, dtype=np.int64).reshape(-1)
        return np.asarray(np.load(path, mmap_mode="r")[rows])
