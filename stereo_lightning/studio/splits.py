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


# Fixed once: the training subsets of every learning curve, and the renders made for them.
TRAIN_SUBSET_SEED = 20220301


def train_subset(count: int, fraction: float) -> np.ndarray | None:
    """Sorted indices of a fixed random ``fraction`` of ``count`` samples (None: all). The
    permutation is seeded once, so a smaller fraction is a subset of a larger one and every
    use with the same fraction picks the same samples: the DataModules' ``train_fraction``
    over a train split, and a render's ``render.only_fraction`` over the same split's
    sequences (sorted by id, as the decoded cache orders a pair set's samples)."""
    if fraction >= 1.0:
        return None
    keep = max(1, round(count * fraction))
    return np.sort(np.random.default_rng(TRAIN_SUBSET_SEED).permutation(count)[:keep])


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
