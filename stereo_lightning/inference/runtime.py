"""Ways to run a trained CNN on one difference image at a time, all with the same call:
``runner(image) -> (3,) float32 tensor`` for a (C, H, W) float32 image.

- ``TorchCNNRunner``: eager PyTorch under ``inference_mode`` on an inference copy of the CNN
  (up-sampling folded into the next conv, see ``fast_cnn``), channels-last by default (the
  fastest layout for these small-channel convolutions on oneDNN). The caller's CNN is not
  modified. ``precision="bf16"`` (the default where the CPU multiplies bf16 natively, see
  ``stereo_lightning.machine.hardware``) runs the convolutions and hidden dense layers with bf16
  weights; the last dense layer and the de-standardisation stay fp32, so the metres are not
  rounded to bf16's 8 bits. ``precision="fp32"`` is the exact path.
- ``OnnxCNNRunner``: the exported ONNX graph in onnxruntime.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch

from stereo_lightning.inference.fast_cnn import inference_cnn
from stereo_lightning.machine.hardware import default_precision
from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.errors import InputSizeMismatch
from stereo_lightning.models.pose import PoseCNN


def as_image_tensor(image: np.ndarray | torch.Tensor, input_size: tuple[int, ...]) -> torch.Tensor:
    """A (C, H, W) difference image → a (1, C, H, W) float32 tensor, checked against the size
    the network takes."""
    tensor = torch.as_tensor(image, dtype=torch.float32)
    if tuple(tensor.shape) != tuple(input_size):
        raise InputSizeMismatch(
            f"expected one difference image of shape {tuple(input_size)}, got {tuple(tensor.shape)}"
        )
    return tensor.unsqueeze(0)


PRECISIONS = ("fp32", "bf16")


class TorchCNNRunner:
    def __init__(
        self,
        cnn: StereoCNN,
        channels_last: bool = True,
        fold_upsampling: bool = True,
        precision: str | None = None,
    ):
        # A PoseCNN: its CNN runs as any CNN here, its heads beside it on the last hidden layer.
        self.pose = None
        if isinstance(cnn, PoseCNN):
            self.pose = copy.deepcopy(cnn).eval()
            cnn = cnn.cnn
        self.precision = precision or default_precision()
        if self.precision not in PRECISIONS:
            raise ValueError(
                f"unknown CNN precision {self.precision!r}; choose one of {', '.join(PRECISIONS)}"
            )
        self.cnn = inference_cnn(cnn) if fold_upsampling else copy.deepcopy(cnn).eval()
        self.input_size = cnn.input_size
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.cnn.to(memory_format=self.memory_format)
        self.dtype = torch.bfloat16 if self.precision == "bf16" else torch.float32
        if self.precision == "bf16":
            self.cnn.features.to(self.dtype)
            self.cnn.regressor[:-1].to(self.dtype)  # the last Linear stays fp32

    def __call__(self, image: np.ndarray | torch.Tensor) -> torch.Tensor:
        batch = as_image_tensor(image, self.input_size).contiguous(memory_format=self.memory_format)
        with torch.inference_mode():
            if self.dtype == torch.float32 and self.pose is None:
                return self.cnn(batch)[0]
            hidden = self.cnn.regressor[:-1](self.cnn.features(batch.to(self.dtype))).float()
            position = self.cnn.output_scaling(self.cnn.regressor[-1](hidden))
            if self.pose is None:
                return position[0]
            return torch.cat([position, *self.pose.head_outputs(hidden)], dim=1)[0]


class OnnxCNNRunner:
    """An exported CNN (see ``stereo_lightning.inference.export``) in onnxruntime."""

    def __init__(self, onnx_path: str | Path, input_size: tuple[int, int, int], threads: int = 0):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads  # 0: onnxruntime's default (one per core)
        options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.session = onnxruntime.InferenceSession(
            str(onnx_path), options, providers=["CPUExecutionProvider"]
        )
        self.input_name = self.session.get_inputs()[0].name
        self.input_size = tuple(input_size)

    def __call__(self, image: np.ndarray | torch.Tensor) -> torch.Tensor:
        batch = as_image_tensor(image, self.input_size).numpy()
        return torch.from_numpy(self.session.run(None, {self.input_name: batch})[0][0])
