"""One stereo pair → (x, y, z), with the training preprocessing and a single-frame CNN."""

from __future__ import annotations

import numpy as np

from stereo_lightning.inference.runtime import TorchCNNRunner
from stereo_lightning.inference.streaming import CNNRunner
from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.preprocessing import network_input


class PairPredictor:
    """``predictor(left, right)``: H×W×3 uint8 images of any (equal) size → (3,) metres."""

    def __init__(self, cnn: StereoCNN, cnn_runner: CNNRunner | None = None):
        self.input_size = cnn.input_size
        self.run_cnn = cnn_runner or TorchCNNRunner(cnn)

    def __call__(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        _, height, width = self.input_size
        return self.run_cnn(network_input(left, right, height, width)).numpy()
