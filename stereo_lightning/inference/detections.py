"""A key-point network's decoded landmarks on a dataset's pairs, in the set's own pixels: what
the geometry is given, kept apart from it so that scripts can score the detections
(``keypoint_hidden_errors.py``) or refit them many ways (``keypoint_consensus_sweep.py``)
after one pass of the network."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stereo_lightning.dataset import Dataset, DatasetError
from stereo_lightning.errors import InputError

BATCH = 16


def decoded_landmarks(checkpoint: Path, root: Path, rows: list[dict]) -> dict[str, np.ndarray]:
    """The network's decoded landmarks for manifest ``rows`` in the set's pixels: ``pixels``
    (N, 2, K, 2), ``confidence`` and ``sigma_px`` (N, 2, K); side 0 is the left image."""
    import cv2
    import torch

    from stereo_lightning.keypoints.heatmaps import decode
    from stereo_lightning.models.keypoint import STRIDE
    from stereo_lightning.models.preprocessing import resize_area, to_chw_float
    from stereo_lightning.models.registry import load_model

    network = load_model(checkpoint).eval()
    if not hasattr(network, "landmarks"):
        raise InputError(f"--ckpt {checkpoint}: not a key-point network's checkpoint")
    _, height, width = network.input_size
    data = Dataset(root)
    rig = data.rig()
    scale = np.array([rig.width / width, rig.height / height])
    found = {"pixels": [], "confidence": [], "sigma_px": []}
    for start in range(0, len(rows), BATCH):
        batch = rows[start : start + BATCH]
        images = []
        for side in ("left_path", "right_path"):
            for row in batch:
                # Checked against its frame record as it is read (a swapped image misleads).
                raw = np.frombuffer(data.image_bytes(row[side]), dtype=np.uint8)
                image = cv2.imdecode(raw, cv2.IMREAD_COLOR)
                if image is None:
                    raise DatasetError(f"{root / row[side]}: missing or unreadable image")
                images.append(to_chw_float(resize_area(image[:, :, ::-1], height, width)))
        with torch.no_grad():
            heat, offsets = network(torch.from_numpy(np.stack(images)))
        pixels, confidence, sigma = (t.double().numpy() for t in decode(heat, offsets, STRIDE))
        n = len(batch)
        found["pixels"].append(np.stack([pixels[:n], pixels[n:]], axis=1) * scale)
        found["confidence"].append(np.stack([confidence[:n], confidence[n:]], axis=1))
        found["sigma_px"].append(np.stack([sigma[:n], sigma[n:]], axis=1) * scale.mean())
    return {key: np.concatenate(parts) for key, parts in found.items()}
