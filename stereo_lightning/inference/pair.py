"""One stereo pair → (x, y, z), with the training preprocessing and a single-frame CNN; with a
``PoseCNN`` also the attitude and the per-axis σ."""

from __future__ import annotations

import time

import numpy as np
import torch

from stereo_lightning.inference.runtime import TorchCNNRunner
from stereo_lightning.inference.streaming import CNNRunner
from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.pose import PoseCNN, matrix_to_euler
from stereo_lightning.models.preprocessing import network_input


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


class KeypointPairPredictor:
    """``predictor(left, right)`` for the stereo key-point network: H×W×3 uint8 RGB images of
    the rig's size → a dict of ``position`` (3,) metres, ``attitude_deg`` (3,), ``sigma_m``
    (3,), ``landmarks_used`` and ``low_confidence`` (no fit, or one turned beyond
    ``max_attitude_deg``: the dataset's rotation noise, where it is given). The network runs
    on both images in one batch (through torch, or an ONNX session's ``run_network``); the
    geometry is the training task's own (``keypoints.estimator``), through the rig the pair
    was taken with."""

    def __init__(self, network, rig, family: str, run_network=None, max_attitude_deg=None):
        from stereo_lightning.keypoints.estimator import KeypointGeometry
        from stereo_lightning.models.keypoint import STRIDE

        _, height, width = network.input_size
        self.size = (width, height)
        self.geometry = KeypointGeometry(
            rig, family, self.size, STRIDE, max_attitude_deg=max_attitude_deg
        )
        self.network = network.eval()
        self.run_network = run_network or self._run_torch

    def _run_torch(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            heat, offsets = self.network(torch.from_numpy(images))
        return heat.numpy(), offsets.numpy()

    def __call__(self, left: np.ndarray, right: np.ndarray) -> dict:
        from stereo_lightning.models.preprocessing import resize_area, to_chw_float

        rig = self.geometry.rig
        for side, image in (("left", left), ("right", right)):
            if image.shape[:2] != (rig.height, rig.width):
                raise ValueError(
                    f"{side} image is {image.shape[1]}x{image.shape[0]}, the rig "
                    f"{rig.width}x{rig.height}: the landmarks are triangulated in its pixels"
                )
        width, height = self.size
        began = time.perf_counter()
        images = np.stack(
            [to_chw_float(resize_area(image, height, width)) for image in (left, right)]
        )
        preprocessed = time.perf_counter()
        heat, offsets = self.run_network(images)
        networked = time.perf_counter()
        found = self.geometry.poses(torch.as_tensor(heat), torch.as_tensor(offsets))
        return {
            **first_pose(found),
            "timings_ms": {
                "preprocess_ms": 1e3 * (preprocessed - began),
                "network_ms": 1e3 * (networked - preprocessed),
                "geometry_ms": 1e3 * (time.perf_counter() - networked),
            },
        }


def first_pose(found: dict) -> dict:
    """The live answer's fields of ``KeypointGeometry.poses``'s first (only) pair."""
    return {
        "position": found["position"][0],
        "attitude_deg": found["attitude"][0],
        "sigma_m": found["sigma"][0],
        "landmarks_used": int(found["used"][0]),
        "low_confidence": bool(found["low_confidence"][0]),
    }


class OnnxKeypointRunner:
    """The key-point network exported to ONNX (``inference.export``), in onnxruntime: a
    ``run_network`` for ``KeypointPairPredictor``. At one thread on the 2-core AMD EPYC it
    ran both images in 12.6 ms against torch's 21.0 (docs/keypoints.md), which is what lets a
    pair's network and its SGBM share two cores. ``onnx_model``: the file, or its bytes."""

    def __init__(self, onnx_model, threads: int = 1):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        # Idle workers spinning after a call take the core the geometry or SGBM runs on next.
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        model = onnx_model if isinstance(onnx_model, bytes) else str(onnx_model)
        self.session = onnxruntime.InferenceSession(
            model, options, providers=["CPUExecutionProvider"]
        )
        self.input_name = self.session.get_inputs()[0].name

    def __call__(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        heat, offsets = self.session.run(None, {self.input_name: images})
        return heat, offsets
