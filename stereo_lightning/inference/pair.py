"""One stereo pair → (x, y, z), with the training preprocessing and a single-frame CNN; with a
``PoseCNN`` also the attitude and the per-axis σ."""

from __future__ import annotations

import numpy as np
import torch

from stereo_lightning.inference.runtime import TorchCNNRunner
from stereo_lightning.inference.streaming import CNNRunner
from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.pose import PoseCNN, matrix_to_euler
from stereo_lightning.preprocessing import network_input


class PairPredictor:
    """``predictor(left, right)``: H×W×3 uint8 images of any (equal) size → (3,) metres; for a
    PoseCNN a dict of ``position`` (3,) metres, ``attitude_deg`` (3,) roll, pitch, yaw and
    ``sigma_m`` (3,) per axis, whichever the network has."""

    def __init__(self, cnn: StereoCNN | PoseCNN, cnn_runner: CNNRunner | None = None):
        self.input_size = cnn.input_size
        self.pose = cnn if isinstance(cnn, PoseCNN) else None
        self.run_cnn = cnn_runner or TorchCNNRunner(cnn)

    def __call__(self, left: np.ndarray, right: np.ndarray) -> np.ndarray | dict:
        _, height, width = self.input_size
        output = self.run_cnn(network_input(left, right, height, width))
        if self.pose is None:
            return output.numpy()
        with torch.no_grad():
            parts = self.pose.split(output[None].float())
            result = {"position": parts["position"][0].numpy()}
            if "rotation" in parts:
                result["attitude_deg"] = matrix_to_euler(parts["rotation"])[0].numpy()
            if "log_sigma" in parts:
                result["sigma_m"] = self.pose.sigma_metres(parts["log_sigma"])[0].numpy()
        return result
