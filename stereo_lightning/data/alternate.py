"""Training on two renders of the same poses: the DataModules' ``train_alternate``.

A photometric randomisation (``train_degradations``) changes exposure, noise and blur, but not
what a path tracer adds: sun, shadows and shading across the airframe. The key-point model
trained on Workbench renders lost 7× of its accuracy on Cycles renders of the same poses
(docs/robustness.md), so the cure is Cycles images in training. Rendering a whole training set
with Cycles costs seconds a pair; rendering the same poses as the main set (same seed, count
and splits, ``render.only_split: train``) keeps every label, landmark and rig identical, so a
training batch can take each sample's image from either render at random, with no second
labelling and no change to what an epoch is.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from stereo_lightning.data.cache import DataError

if TYPE_CHECKING:
    from stereo_lightning.data.datamodules import MemmapSplit

LABEL_TOLERANCE_M = 1e-4  # the same pose written by two renders: equal to float32 rounding


class AlternateRenders:
    """The alternate render's cached train split, indexed by sample id, and how often a
    training sample takes its image from it (``share``)."""

    def __init__(self, split: MemmapSplit, share: float):
        self.split = split
        self.share = float(share)
        self.row_of = {int(s): row for row, s in enumerate(split.sample_ids.tolist())}

    def check_same_poses(self, sample_ids: np.ndarray, labels: np.ndarray, root: Path) -> None:
        """Every training sample must be in the alternate render, at the same label."""
        missing = [int(s) for s in sample_ids if int(s) not in self.row_of]
        if missing:
            raise DataError(
                f"train_alternate {root}: no train sample {missing[0]} ({len(missing)} of "
                f"{len(sample_ids)} missing): render the same config's poses (same seed, count "
                "and splits) into it"
            )
        rows = self.rows(sample_ids)
        worst = float(np.abs(self.split.labels[rows] - labels).max()) if len(rows) else 0.0
        if worst > LABEL_TOLERANCE_M:
            raise DataError(
                f"train_alternate {root}: its labels differ from the training set's by up to "
                f"{worst:.3f} m: another plan's poses, not another render of these"
            )

    def rows(self, sample_ids) -> np.ndarray:
        return np.array([self.row_of[int(s)] for s in sample_ids], dtype=np.int64)

    def swap(self, images: torch.Tensor, sample_ids: torch.Tensor) -> torch.Tensor:
        """``images`` (uint8, as batched) with a random ``share`` of its samples' images
        replaced by the alternate render's of the same samples."""
        take = torch.rand(len(images), device=images.device) < self.share
        if not bool(take.any()):
            return images
        chosen = torch.nonzero(take).flatten()
        rows = self.rows(sample_ids[chosen].tolist())
        memmap = self.split.images
        order = np.argsort(rows)  # one sorted fancy-index of the memmap
        stored = np.empty((len(rows), *memmap.shape[1:]), dtype=memmap.dtype)
        stored[order] = memmap[rows[order]]
        images = images.clone()
        images[chosen] = torch.from_numpy(stored).to(images.device)
        return images
