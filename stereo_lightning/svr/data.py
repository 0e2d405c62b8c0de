"""The sphere data as the SVR sees it: the CNNs' own cached split arrays, one image per sample.

Images come from `stereo_lightning.data.cache.load_split_arrays` (the one loader of the project)
always in RGB: the HOG step itself turns them grey when a candidate asks for it, so one cache
serves both colour settings of the grid.

View: the thesis's SVR saw one camera image of the sphere, so the default is the left image;
``diff`` (|L − R|, the CNNs' input) and ``right`` are options.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.manifest import HOLDOUT, TEST, TRAIN, ManifestError

VIEWS = ("left", "right", "diff")
DEFAULT_VIEW = "left"
DEFAULT_SIZE = (640, 360)  # docs/thesis.md §1's rendered resolution, used when the card gives none
REQUIRED_SPLITS = (TRAIN, HOLDOUT, TEST)


@dataclass(frozen=True)
class Split:
    images: np.ndarray  # (N, H, W, 3) uint8
    labels: np.ndarray  # (N, 3) float32, metres
    sample_ids: np.ndarray  # (N,) int64

    def __len__(self) -> int:
        return len(self.labels)


def split_counts(root: Path) -> dict[str, int]:
    """Rows per split; refuses a manifest without the splits the search needs."""
    found = Dataset(root).split_counts()
    missing = [s for s in REQUIRED_SPLITS if found.get(s, 0) == 0]
    if missing:
        raise ManifestError(
            f"{root}: manifest has no {' or '.join(missing)} split (it has "
            f"{', '.join(sorted(found)) or 'none'}); the SVR search needs train, holdout and test"
        )
    return found


def native_size(root: Path) -> tuple[int, int]:
    """(W, H) from the dataset card, else docs/thesis.md §1's rendered resolution."""
    return Dataset(root).resolution() or DEFAULT_SIZE


def load_split(root: Path, split: str, size: tuple[int, int], view: str) -> Split:
    from stereo_lightning.data.cache import load_split_arrays

    if view not in VIEWS:
        raise ManifestError(f"view {view!r} is not one of {', '.join(VIEWS)}")
    arrays = load_split_arrays(Path(root), split, size=size, view=view, grayscale=False)
    return Split(arrays.images, arrays.labels, arrays.sample_ids)
