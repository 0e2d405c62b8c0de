"""Train / validation / test assignment, by sequence (a single-frame sample is its own sequence).

The config gives the split sizes at the thesis size; at that size they are used exactly, at any
other size the same fractions are rounded by the largest-remainder method (so the sizes always
add up to the count). Which sequence lands where is a seeded permutation: deterministic from
the dataset seed, independent of sharding and workers.
"""

from __future__ import annotations

import numpy as np

from stereo_lightning.dataset.manifest import SPLITS
from stereo_lightning.studio import seeding
from stereo_lightning.studio.config import SplitsConfig


def split_sizes(splits: SplitsConfig, total: int) -> dict[str, int]:
    """Sizes per split for ``total`` sequences, in SPLITS order, zero-size splits left out."""
    wanted = {name: size for name, size in splits.counts().items() if size > 0}
    thesis_total = sum(wanted.values())
    names = [name for name in SPLITS if name in wanted]
    quotas = np.array([wanted[name] * total / thesis_total for name in names])
    sizes = np.floor(quotas).astype(int)
    remainder = total - int(sizes.sum())
    # Largest fractional parts first; ties go to the earlier split (stable sort).
    order = np.argsort(-(quotas - sizes), kind="stable")
    sizes[order[:remainder]] += 1
    return {name: int(size) for name, size in zip(names, sizes, strict=True)}


def assign_splits(seed: int, splits: SplitsConfig, total: int) -> np.ndarray:
    """Split name of each of the ``total`` sequences (object array indexed by sequence id)."""
    sizes = split_sizes(splits, total)
    permutation = seeding.generator(seed, 0, seeding.SPLITS).permutation(total)
    assigned = np.empty(total, dtype=object)
    start = 0
    for name, size in sizes.items():
        assigned[permutation[start : start + size]] = name
        start += size
    return assigned
