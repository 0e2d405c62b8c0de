"""Position-regression metrics (docs/thesis.md §6), as torchmetrics, so they sync across devices.

All of them accumulate per step and compute once per epoch: R² and a percentile are not
averages of per-batch values (and R² of a batch of one is undefined).
"""

from __future__ import annotations

import torch
from torchmetrics import MeanAbsoluteError, Metric, MetricCollection, R2Score

AXES = ("x", "y", "z")


class _ErrorMetric(Metric):
    """A metric of position errors, lower better, from per-batch state."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False


class _RootMeanSquare(_ErrorMetric):
    """sqrt(mean of the squared errors that ``squared`` picks from a batch), metres."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("sum_squared", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def squared(self, preds: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def update(self, preds: torch.Tensor, target: torch.Tensor) -> None:
        squared = self.squared(preds, target)
        self.sum_squared += squared.sum()
        self.count += squared.numel()

    def compute(self) -> torch.Tensor:
        return (self.sum_squared / self.count).sqrt().float()


class EuclideanRMSE(_RootMeanSquare):
    """sqrt(mean over samples of the squared Euclidean distance), metres: the thesis's RMSE."""

    def squared(self, preds: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return (preds.detach().double() - target.double()).pow(2).sum(dim=-1)


class AxisRMSE(_RootMeanSquare):
    """RMSE of one axis (0 = x, 1 = y, 2 = z), metres."""

    def __init__(self, axis: int, **kwargs):
        super().__init__(**kwargs)
        self.axis = axis

    def squared(self, preds: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return (preds.detach()[..., self.axis].double() - target[..., self.axis].double()).pow(2)


class EuclideanErrorPercentile(_ErrorMetric):
    """The q-quantile of the Euclidean error over all samples of the epoch, metres."""

    def __init__(self, q: float = 0.95, **kwargs):
        super().__init__(**kwargs)
        self.q = q
        self.add_state("errors", default=[], dist_reduce_fx="cat")

    def update(self, preds: torch.Tensor, target: torch.Tensor) -> None:
        self.errors.append((preds.detach().float() - target.float()).norm(dim=-1).reshape(-1))

    def compute(self) -> torch.Tensor:
        errors = self.errors if isinstance(self.errors, torch.Tensor) else torch.cat(self.errors)
        return torch.quantile(errors.float(), self.q)


def position_metric_collection(prefix: str = "") -> MetricCollection:
    """rmse, rmse_x/y/z, mae (mean absolute coordinate error), r2 (averaged over the three
    axes), p95 (95th percentile of the Euclidean error); keys get `prefix` (e.g. "val_")."""
    metrics = {
        "rmse": EuclideanRMSE(),
        **{f"rmse_{name}": AxisRMSE(axis) for axis, name in enumerate(AXES)},
        "mae": MeanAbsoluteError(),
        "r2": R2Score(multioutput="uniform_average"),
        "p95": EuclideanErrorPercentile(0.95),
    }
    return MetricCollection(metrics, prefix=prefix or None, compute_groups=False)
