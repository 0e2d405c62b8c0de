"""The two tasks of the thesis: a CNN on one difference image (chapter III) and a CNN-LSTM on
a sequence of them (chapter IV)."""

from __future__ import annotations

import torch

from stereo_lightning.models import build_cnn, build_cnn_lstm
from stereo_lightning.models.errors import ModelError
from stereo_lightning.tasks.base import BaseTask, adam


class PositionRegressionTask(BaseTask):
    """(x, y, z) of the receiver from one |L − R| image.

    Args:
        arch: CNN name: small, medium, large, yolo, yolo_strided or tiny.
        input_size: (W, H) of the input images; fixed by the thesis CNNs (640×360 for small,
            320×180 for the others), free for tiny.
        in_channels: 3 (RGB difference) or 1 (grayscale; tiny only).
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        plot_residuals: draw residual plots at validation and test.
        channels_last: keep the convolution weights NHWC, the layout the DataModules deliver
            (faster on CPU and on GPU tensor cores; the weights' values are unchanged).
    """

    run_name_arg = "arch"

    def __init__(
        self,
        arch: str = "yolo",
        input_size: tuple[int, int] = (320, 180),
        in_channels: int = 3,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        plot_residuals: bool = True,
        channels_last: bool = True,
    ):
        super().__init__()

    @property
    def input_shape(self) -> tuple[int, int, int]:
        width, height = self.hparams.input_size
        return (self.hparams.in_channels, height, width)

    def configure_models(self) -> None:
        if self.hparams.lr <= 0:
            raise ModelError(f"lr must be positive, got {self.hparams.lr}")
        self.model = self.build_model()
        if self.hparams.channels_last:
            self.model.to(memory_format=torch.channels_last)

    def build_model(self):
        return build_cnn(self.hparams.arch, input_size=self.input_shape)


class SequenceRegressionTask(BaseTask):
    """(x, y, z) in the last frame from a sequence of |L − R| images: CNN per frame, then one
    LSTM per axis (docs/thesis.md §4).

    Args:
        cnn_arch: the per-frame CNN: the one the checkpoint holds for the transfer variants
            (medium on 12–50 m, yolo on 12–20 m in the thesis), yolo_strided for full-train.
        variant: transfer-train (CNN from cnn_checkpoint, all trainable), transfer-static
            (CNN from cnn_checkpoint, frozen) or full-train (random CNN).
        cnn_checkpoint: a checkpoint of a PositionRegressionTask with the same cnn_arch and
            input size (required by the transfer variants). Only read when the task is built
            anew; a CNN-LSTM checkpoint carries its own CNN weights.
        input_size: (W, H) of each frame.
        frames: images per sequence.
        hidden: LSTM hidden units per axis.
        lr: Adam learning rate.
        cnn_lr_factor: the CNN's learning rate is ``lr · cnn_lr_factor`` (1: one rate for
            all, the thesis's setting). Below 1 protects a transferred CNN from the large
            gradients of a head that is still random: on the demo's 46 training sequences,
            Transfer-train at one rate of 1e-3 took the CNN's own last-frame RMSE from 1.7 m
            to 6.4 m within the first epoch, and the CNN-LSTM never beat the mean.
        cnn_warmup_epochs: Transfer-train only: the CNN stays frozen for this many epochs
            while the random head learns to use it, then trains at ``lr · cnn_lr_factor``. On
            the demo's data even a 10× lower rate from the start took the CNN's last-frame
            RMSE from 1.7 m to 4.2 m.
        weight_decay: Adam weight decay.
        plot_residuals: draw residual plots at validation and test.
        channels_last: keep the CNN's convolution weights NHWC (see PositionRegressionTask).
    """

    run_name_arg = "variant"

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
    ):
        super().__init__()

    def build_model(self):
        return build_cnn_lstm(
            self.hparams.cnn_arch,
            self.hparams.variant,
            self.hparams.cnn_checkpoint,
            self.hparams.hidden,
            sequence_length=self.hparams.frames,
            cnn_input_size=self.input_shape[1:],
            uncertainty=self.hparams.get("uncertainty", False),  # PoseSequenceRegressionTask's
        )

    @property
    def target_scaling(self):
        """The head's de-standardisation; a transferred CNN keeps its own (it still hands the
        head per-frame positions in metres)."""
        return self.model.head.output_scaling

    @property
    def input_shape(self) -> tuple[int, int, int, int]:
        width, height = self.hparams.input_size
        return (self.hparams.frames, 3, height, width)

    def on_train_epoch_start(self) -> None:
        if self.hparams.variant.replace("_", "-") == "transfer-train":
            self.model.set_cnn_frozen(self.current_epoch < self.hparams.cnn_warmup_epochs)
        super().on_train_epoch_start()

    def learning_rate_names(self, groups: int) -> list[str]:
        return ["lr_head", "lr_cnn"][:groups]

    def configure_optimizers(self):
        head = [p for p in self.model.head.parameters() if p.requires_grad]
        cnn = [p for p in self.model.cnn.parameters() if p.requires_grad]
        groups = [{"params": head, "lr": self.hparams.lr}]
        if cnn:  # none in Transfer-static
            groups.append({"params": cnn, "lr": self.hparams.lr * self.hparams.cnn_lr_factor})
        return adam(groups, weight_decay=self.hparams.weight_decay)

    def configure_models(self) -> None:
        if self.hparams.lr <= 0:
            raise ModelError(f"lr must be positive, got {self.hparams.lr}")
        if not 0 < self.hparams.cnn_lr_factor <= 1:
            raise ModelError(f"cnn_lr_factor must be in (0, 1], got {self.hparams.cnn_lr_factor}")
        if self.hparams.cnn_warmup_epochs < 0:
            raise ModelError(
                f"cnn_warmup_epochs must be 0 or more, got {self.hparams.cnn_warmup_epochs}"
            )
        variant, checkpoint = self.hparams.variant, self.hparams.cnn_checkpoint
        if variant.replace("_", "-").startswith("transfer") and checkpoint is None:
            raise ModelError(
                f"variant {variant} starts from a trained CNN: set model.init_args.cnn_checkpoint"
            )
        self.model = self.build_model()
        if self.hparams.channels_last:
            self.model.cnn.to(memory_format=torch.channels_last)
