"""Target standardisation that lives inside the network, so every output is in metres.

A network's last linear layer starts with outputs near 0 (Glorot init, zero bias), while the
targets sit around x ≈ 16 m with spreads of 2–6 m per axis. With the loss in metres the first
hundreds of Adam steps go into growing the output to the targets' mean, and the axes weigh in
by their spread. So every network ends in a fixed affine map, ``raw · std + mean``, with the
per-axis mean and standard deviation of its training split's targets: the layers before it
regress standardised targets (about zero mean, unit spread), and the network's output, in
every consumer (tasks, metrics, plots, ONNX export, the live predictors), is in metres.

The statistics are buffers, not parameters: they travel in every ``state_dict`` and checkpoint,
no optimiser touches them, and the parameter counts of docs/thesis.md §4 are unchanged. A fresh
network holds the identity (mean 0, std 1), which is also what weights saved before this existed
mean.
"""

from __future__ import annotations

from collections.abc import MutableMapping

import numpy as np
import torch
from torch import nn

#: The smallest standard deviation used: an axis the training split never varies in (a single
#: x-plane, say) is then only centred, not blown up.
MIN_STD = 1e-3
BUFFERS = ("mean", "std")


class TargetScaling(nn.Module):
    """(N, k) standardised outputs → (N, k) metres: ``raw · std + mean``."""

    def __init__(self, features: int = 3):
        super().__init__()
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("std", torch.ones(features))

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        return torch.addcmul(self.mean, raw, self.std)

    def standardise(self, metres: torch.Tensor) -> torch.Tensor:
        """The inverse map: metres → standardised units."""
        return (metres - self.mean) / self.std

    @property
    def is_identity(self) -> bool:
        """True while no statistics have been set (a fresh network)."""
        if self.mean.is_meta:
            return False
        return bool((self.mean == 0).all() and (self.std == 1).all())

    def set_statistics(self, mean, std) -> None:
        """Store per-axis mean and std (metres); std is floored at ``MIN_STD``."""
        mean = torch.as_tensor(np.asarray(mean, dtype=np.float64), dtype=self.mean.dtype)
        std = torch.as_tensor(np.asarray(std, dtype=np.float64), dtype=self.std.dtype)
        if mean.shape != self.mean.shape or std.shape != self.std.shape:
            raise ValueError(
                f"expected {tuple(self.mean.shape)} statistics, got mean {tuple(mean.shape)} "
                f"and std {tuple(std.shape)}"
            )
        if not (torch.isfinite(mean).all() and torch.isfinite(std).all()):
            raise ValueError(f"target statistics must be finite, got mean {mean}, std {std}")
        with torch.no_grad():
            self.mean.copy_(mean)
            self.std.copy_(std.clamp(min=MIN_STD))

    def extra_repr(self) -> str:
        if self.mean.is_meta:
            return "meta"
        mean, std = (", ".join(f"{v:.3g}" for v in t.tolist()) for t in (self.mean, self.std))
        return f"mean=({mean}), std=({std})"


def target_statistics(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis mean and (population) standard deviation of (N, k) targets, in float64."""
    labels = np.asarray(labels, dtype=np.float64)
    if labels.ndim != 2 or len(labels) == 0:
        raise ValueError(f"expected (N, k) targets with N ≥ 1, got shape {labels.shape}")
    return labels.mean(axis=0), labels.std(axis=0)


def fill_missing_scaling(
    module: nn.Module, state: MutableMapping[str, object], prefix: str = ""
) -> list[str]:
    """Add the identity statistics for every ``TargetScaling`` of ``module`` that ``state``
    (keys under ``prefix``) lacks: weights saved before the scaling existed were trained in
    metres, which the identity reproduces exactly. Returns the keys added."""
    added = []
    for name, child in module.named_modules():
        if not isinstance(child, TargetScaling):
            continue
        for buffer in BUFFERS:
            key = f"{prefix}{name}.{buffer}"
            if key not in state:
                fresh = TargetScaling(len(child.mean))
                state[key] = getattr(fresh, buffer)
                added.append(key)
    return added
