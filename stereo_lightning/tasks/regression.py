"""The two tasks of the thesis: a CNN on one difference image (chapter III) and a CNN-LSTM on
a sequence of them (chapter IV)."""

from __future__ import annotations

import torch

from stereo_lightning.models import build_cnn, build_cnn_lstm
from stereo_lightning.models.errors import ModelError
from stereo_lightning.tasks.base import BaseTask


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
        self.model = build_cnn(self.hparams.arch, input_size=self.input_shape)
        if self.hparams.channels_last:
            self.model.to(memory_format=torch.channels_last)


class SequenceRegressionTask(BaseTask):
    """(x, y, z) in the last frame from a sequence of |L − R| images: CNN per frame, then one
    LSTM per axis (SPEC §4).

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
        weight_decay: Adam weight decay.
        plot_residuals: draw residual plots at validation and test.
        channels_last: keep the CNN's convolution weights NHWC (see PositionRegressionTask).
    """

    def __init__(
        self,
        cnn_arch: str = "yolo",
        variant: str = "transfer-train",
        cnn_checkpoint: str | None = None,
        input_size: tuple[int, int] = (320, 180),
        frames: int = 4,
        hidden: int = 2048,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        plot_residuals: bool = True,
        channels_last: bool = True,
    ):
        super().__init__()

    @property
    def target_scaling(self):
        """The head's de-standardisation; a transferred CNN keeps its own (it still hands the
        head per-frame positions in metres)."""
        return self.model.head.output_scaling

    @property
    def input_shape(self) -> tuple[int, int, int, int]:
        width, height = self.hparams.input_size
        return (self.hparams.frames, 3, height, width)

    def configure_models(self) -> None:
        if self.hparams.lr <= 0:
            raise ModelError(f"lr must be positive, got {self.hparams.lr}")
        variant, checkpoint = self.hparams.variant, self.hparams.cnn_checkpoint
        if variant.replace("_", "-").startswith("transfer") and checkpoint is None:
            raise ModelError(
                f"variant {variant} starts from a trained CNN: set model.init_args.cnn_checkpoint"
            )
        self.model = build_cnn_lstm(
            self.hparams.cnn_arch,
            self.hparams.variant,
            self.hparams.cnn_checkpoint,
            self.hparams.hidden,
            sequence_length=self.hparams.frames,
            cnn_input_size=self.input_shape[1:],
        )
        if self.hparams.channels_last:
            self.model.cnn.to(memory_format=torch.channels_last)
