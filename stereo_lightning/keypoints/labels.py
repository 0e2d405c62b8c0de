"""Key-point labels of a rendered dataset, from what it already records (numpy only).

Every frame's pose (manifest) and its true rig (card + manifest, ``Dataset.true_rig``) place
each landmark of its receiver family (``landmarks.py``) in both images; a landmark outside an
image, or behind the camera, is marked as not visible there. Datasets that mix families get
one row of landmarks per family's own template, padded to the largest with ``valid`` False.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_lightning.dataset import Dataset
from stereo_lightning.keypoints.geometry import project_landmarks
from stereo_lightning.keypoints.landmarks import template

DEFAULT_FAMILY = "a10"
_POSE_COLUMNS = ["sample_id", "sequence_id", "x", "y", "z", "roll", "pitch", "yaw"]


@dataclass(frozen=True)
class DatasetLandmarks:
    sample_ids: np.ndarray  # (N,)
    families: np.ndarray  # (N,) family name of each frame
    pixels: np.ndarray  # (N, 2, K, 2) left/right pixel coordinates
    visible: np.ndarray  # (N, 2, K) inside that image and in front of its camera
    valid: np.ndarray  # (N, K) the landmark exists for the frame's family


def dataset_landmarks(root: Path, split: str | None = None) -> DatasetLandmarks:
    """Landmark labels for every frame of ``root`` (or one split), in sample order."""
    dataset = Dataset(root)
    table = dataset.manifest(split=split)
    columns = {name: table[name].to_numpy(zero_copy_only=False) for name in _POSE_COLUMNS}
    families = (
        np.asarray(table["receiver_family"].to_pylist(), dtype=object)
        if "receiver_family" in table.column_names
        else np.full(table.num_rows, None, dtype=object)
    )
    families = np.array([f or DEFAULT_FAMILY for f in families], dtype=object)
    templates = {name: template(name)[1] for name in set(families.tolist())}
    size = max(len(points) for points in templates.values())
    count = table.num_rows
    pixels = np.zeros((count, 2, size, 2))
    visible = np.zeros((count, 2, size), dtype=bool)
    valid = np.zeros((count, size), dtype=bool)
    rigs: dict[int, object] = {}
    for i in range(count):
        sequence = int(columns["sequence_id"][i])
        if sequence not in rigs:
            rigs[sequence] = dataset.true_rig(sequence)
        body = templates[families[i]]
        position = [columns[a][i] for a in "xyz"]
        attitude = [columns[a][i] for a in ("roll", "pitch", "yaw")]
        labels = project_landmarks(rigs[sequence], position, attitude, body)
        k = len(body)
        pixels[i, :, :k] = labels.pixels
        visible[i, :, :k] = labels.inside & (labels.depth > 0)
        valid[i, :k] = True
    return DatasetLandmarks(columns["sample_id"], families, pixels, visible, valid)
