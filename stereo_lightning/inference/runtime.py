"""Ways to run a trained CNN on one difference image at a time, all with the same call:
``runner(image) -> (3,) float32 tensor`` for a (C, H, W) float32 image.

- ``TorchCNNRunner``: eager PyTorch under ``inference_mode`` on an inference copy of the CNN
  (up-sampling folded into the next conv, see ``fast_cnn``), channels-last by default (the
  fastest layout for these small-channel convolutions on oneDNN). The caller's CNN is not
  modified.
- ``OnnxCNNRunner``: the exported ONNX graph in onnxruntime.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch

from stereo_lightning.inference.fast_cnn import inference_cnn
from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.errors import InputSizeMismatch


def as_image_tensor(image: np.ndarray | torch.Tensor, input_size: tuple[int, ...]) -> torch.Tensor:
    """A (C, H, W) difference image → a (1, C, H, W) float32 tensor, checked against the size
    the network takes."""
    tensor = torch.as_tensor(image, dtype=torch.float32)
    if tuple(tensor.shape) != tuple(input_size):
        raise InputSizeMismatch(
            f"expected one difference image of shape {tuple(input_size)}, got {tuple(tensor.shape)}"
        )
    return tensor.unsqueeze(0)


class TorchCNNRunner:
    def __init__(self, cnn: StereoCNN, channels_last: bool = True, fold_upsampling: bool = True):
        self.cnn = inference_cnn(cnn) if fold_upsampling else copy.deepcopy(cnn).eval()
        self.input_size = cnn.input_size
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.cnn.to(memory_format=self.memory_format)

    def __call__(self, image: np.ndarray | torch.Tensor) -> torch.Tensor:
        batch = as_image_tensor(image, self.input_size).contiguous(memory_format=self.memory_format)
        with torch.inference_mode():
            return self.cnn(batch)[0]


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
