"""Beyond the thesis: position with attitude and/or a per-axis uncertainty (docs/pose.md).

``PoseRegressionTask`` (one |L − R|, a ``PoseCNN``) and ``PoseSequenceRegressionTask`` (a
CNN-LSTM whose CNN is a transferred pose CNN, with σ on its LSTM states) train the position
exactly as their thesis counterparts (MSE on standardised targets); the pose heads add:

    loss = MSE(position) + attitude_weight · ‖R̂ − R‖²_F + NLL(σ | detached residual)

Logged per epoch beside the position metrics (``<stage>_`` prefix): ``rotation_rmse_deg``
(geodesic), ``rotation_p95_deg``, ``roll/pitch/yaw_rmse_deg``; and ``coverage_1sigma``,
``coverage_2sigma`` (the share of per-axis errors inside 1σ and 2σ; a calibrated Gaussian
gives 0.683 and 0.954), ``nll`` (per axis, metres) and ``sigma_mean_m``. Predictions carry
roll/pitch/yaw (degrees) and σ per axis (metres).
"""

from __future__ import annotations

import math

import torch

from stereo_lightning.models import build_cnn
from stereo_lightning.models.errors import ModelError
from stereo_lightning.models.pose import (
    PoseCNN,
    compose,
    euler_to_matrix,
    gaussian_nll,
    geodesic_deg,
    matrix_to_euler,
    ray_rotation,
    rotation_loss,
)
from stereo_lightning.tasks.regression import PositionRegressionTask, SequenceRegressionTask


class PoseTraining:
    """The losses, metrics and predictions of a network with ``split`` (PoseCNN, or a CNNLSTM
    with pose heads), for a task whose position training is the thesis's. Put it before the
    task class: ``class X(PoseTraining, PositionRegressionTask)``."""

    attitude_weight = 1.0
    run_name_tag = "pose-"

    # -- steps ---------------------------------------------------------------------------------
    def _outputs_and_losses(self, batch: dict) -> tuple[dict, dict]:
        parts = self.model.split(self(batch["image"]))
        scaling = self.target_scaling
        residual = scaling.standardise(parts["position"]) - scaling.standardise(batch["target"])
        losses = {"position": (residual**2).mean()}
        if "rotation" in parts:
            parts["true_rotation"] = euler_to_matrix(batch["attitude"])
            if "relative_rotation" in parts:  # against the true line of sight's frame
                ray = ray_rotation(batch["target"])
                relative = compose(ray.transpose(1, 2), parts["true_rotation"])
                losses["attitude"] = rotation_loss(parts["relative_rotation"], relative)
            else:
                losses["attitude"] = rotation_loss(parts["rotation"], parts["true_rotation"])
        if "log_sigma" in parts:
            losses["nll"] = gaussian_nll(residual.detach().float(), parts["log_sigma"].float())
        return parts, losses

    def _total(self, losses: dict) -> torch.Tensor:
        total = losses["position"]
        if "attitude" in losses:
            weight = self.hparams.get("attitude_weight", self.attitude_weight)
            total = total + weight * losses["attitude"]
        if "nll" in losses:
            total = total + losses["nll"]
        return total

    def _predict_and_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        parts, losses = self._outputs_and_losses(batch)
        self._last_parts, self._last_losses = parts, losses
        return parts["position"], self._total(losses)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        loss = super().training_step(batch, batch_idx)
        size = len(batch["target"])
        for name, value in self._last_losses.items():
            self.log(f"train_loss_{name}", value, on_step=False, on_epoch=True, batch_size=size)
        self._collect("train", batch)
        return loss

    def _evaluation_step(self, batch: dict, stage: str) -> None:
        super()._evaluation_step(batch, stage)
        self._collect(stage, batch)

    def _collect(self, stage: str, batch: dict) -> None:
        parts = self._last_parts
        entry = {"position": parts["position"].detach().float(), "target": batch["target"].float()}
        if "rotation" in parts:
            entry["rotation"] = parts["rotation"].detach()
            entry["true_rotation"] = parts["true_rotation"]
        if "log_sigma" in parts:
            entry["sigma"] = self.sigma_metres(parts["log_sigma"].detach())
        self._pose_outputs.setdefault(stage, []).append(entry)

    def sigma_metres(self, log_sigma: torch.Tensor) -> torch.Tensor:
        return self.model.sigma_metres(log_sigma)

    def on_train_epoch_start(self) -> None:
        self._pose_outputs["train"] = []
        super().on_train_epoch_start()

    def on_train_epoch_end(self) -> None:
        self._log_pose_metrics("train")

    def on_validation_epoch_start(self) -> None:
        self._pose_outputs["val"] = []
        super().on_validation_epoch_start()

    def on_validation_epoch_end(self) -> None:
        if not self.trainer.sanity_checking:
            self._log_pose_metrics("val")
        super().on_validation_epoch_end()

    def on_test_epoch_start(self) -> None:
        self._pose_outputs["test"] = []
        super().on_test_epoch_start()

    def on_test_epoch_end(self) -> None:
        self._log_pose_metrics("test")
        super().on_test_epoch_end()

    def _log_pose_metrics(self, stage: str) -> None:
        outputs = self._pose_outputs.pop(stage, [])
        if not outputs:
            return
        joined = {key: torch.cat([o[key] for o in outputs]) for key in outputs[0]}
        if self.trainer.world_size > 1:
            joined = {k: self.all_gather(v).flatten(0, 1) for k, v in joined.items()}
        for name, value in pose_metrics(joined).items():
            self.log(f"{stage}_{name}", value, on_step=False, on_epoch=True, rank_zero_only=True)

    def predict_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> dict:
        parts = self.model.split(self(batch["image"]))
        out = {
            "sample_id": batch["sample_id"],
            "predicted": parts["position"].float(),
            "target": batch["target"].float(),
            "split": batch.get("split", ""),
        }
        if "rotation" in parts:
            out["attitude_pred"] = matrix_to_euler(parts["rotation"])
            out["attitude_true"] = batch["attitude"].float()
        if "log_sigma" in parts:
            out["sigma"] = self.sigma_metres(parts["log_sigma"])
        return out


class PoseRegressionTask(PoseTraining, PositionRegressionTask):
    """PositionRegressionTask plus:

    Args:
        attitude: regress the receiver's attitude (6-D rotation head).
        uncertainty: regress a per-axis σ of the position (Gaussian NLL).
        attitude_weight: weight of the rotation loss against the position's MSE.
        allocentric: regress the attitude relative to the line of sight to the receiver (what
            the image shows; models/pose.py), turned into the world attitude with the
            predicted position.
    """

    def __init__(
        self,
        arch: str = "yolo",
        input_size: tuple[int, int] = (320, 180),
        in_channels: int = 3,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        plot_residuals: bool = True,
        channels_last: bool = True,
        attitude: bool = True,
        uncertainty: bool = False,
        attitude_weight: float = 1.0,
        allocentric: bool = False,
    ):
        super().__init__(
            arch, input_size, in_channels, lr, weight_decay, plot_residuals, channels_last
        )

    def configure_models(self) -> None:
        if not (self.hparams.attitude or self.hparams.uncertainty):
            raise ModelError("PoseRegressionTask needs attitude, uncertainty or both")
        weight = self.hparams.attitude_weight
        if weight < 0:
            raise ModelError(f"attitude_weight must be 0 or more, got {weight}")
        super().configure_models()
        self._pose_outputs: dict[str, list[dict]] = {}

    def build_model(self) -> PoseCNN:
        cnn = build_cnn(self.hparams.arch, input_size=self.input_shape)
        hp = self.hparams
        return PoseCNN(cnn, hp.attitude, hp.uncertainty, hp.get("allocentric", False))


class PoseSequenceRegressionTask(PoseTraining, SequenceRegressionTask):
    """SequenceRegressionTask with the pose heads: the attitude of a transferred pose CNN
    (``cnn_checkpoint`` of a PoseRegressionTask with ``attitude``), and with ``uncertainty`` a
    per-axis σ on the LSTM states. Other arguments as SequenceRegressionTask's."""

    def __init__(
        self,
        cnn_arch: str = "yolo",
        variant: str = "transfer-train",
        cnn_checkpoint: str | None = None,
        input_size: tuple[int, int] = (320, 180),
        frames: int = 4,
        hidden: int = 2048,
        lr: float = 1e-3,
        cnn_lr_factor: float = 1.0,
        cnn_warmup_epochs: int = 0,
        weight_decay: float = 0.0,
        plot_residuals: bool = True,
        channels_last: bool = True,
        uncertainty: bool = True,
        attitude_weight: float = 1.0,
    ):
        super().__init__(
            cnn_arch, variant, cnn_checkpoint, input_size, frames, hidden, lr, cnn_lr_factor,
            cnn_warmup_epochs, weight_decay, plot_residuals, channels_last,
        )  # fmt: skip

    def configure_models(self) -> None:
        super().configure_models()
        if not (self.model.attitude or self.model.uncertainty):
            raise ModelError(
                "PoseSequenceRegressionTask needs uncertainty or a pose CNN in cnn_checkpoint"
            )
        self._pose_outputs = {}


def pose_metrics(joined: dict[str, torch.Tensor]) -> dict[str, float]:
    """The attitude and calibration metrics of one epoch's collected outputs."""
    metrics = {}
    if "rotation" in joined:
        angle = geodesic_deg(joined["rotation"], joined["true_rotation"]).double()
        metrics["rotation_rmse_deg"] = float(angle.pow(2).mean().sqrt())
        metrics["rotation_p95_deg"] = float(torch.quantile(angle, 0.95))
        predicted = matrix_to_euler(joined["rotation"]).double()
        true = matrix_to_euler(joined["true_rotation"]).double()
        error = torch.remainder(predicted - true + 180.0, 360.0) - 180.0
        for k, name in enumerate(("roll", "pitch", "yaw")):
            metrics[f"{name}_rmse_deg"] = float(error[:, k].pow(2).mean().sqrt())
    if "sigma" in joined:
        error = (joined["position"] - joined["target"]).abs().double()
        sigma = joined["sigma"].double()
        metrics["coverage_1sigma"] = float((error <= sigma).double().mean())
        metrics["coverage_2sigma"] = float((error <= 2 * sigma).double().mean())
        nll = torch.log(sigma) + 0.5 * (error / sigma) ** 2 + 0.5 * math.log(2 * math.pi)
        metrics["nll"] = float(nll.mean())
        metrics["sigma_mean_m"] = float(sigma.mean())
    return metrics
