"""Key-point labels of a rendered dataset, from what it already records (numpy only).

Every frame's pose (manifest) and its true rig (card + manifest, ``Dataset.true_rig``) place
each landmark of its receiver family (``landmarks.py``) in both images; a landmark outside an
image, or behind the camera, is marked as not visible there. Where the dataset has a depth
pass, a landmark that something nearer covers (the aircraft itself, the boom) is marked
``hidden`` in that image. Datasets that mix families get one row of landmarks per family's
own template, padded to the largest with ``valid`` False.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.depth import read_depth
from stereo_lightning.keypoints.geometry import project_landmarks
from stereo_lightning.keypoints.landmarks import template

DEFAULT_FAMILY = "a10"
# A landmark is hidden where the depth pass, at its pixel, is nearer than it by more than this.
# Some landmarks lie inside the skin (an engine's centre sits half a nacelle behind it), so the
# margin is a metre: what hides a landmark is another part of the aircraft or the boom.
HIDDEN_MARGIN_M = 1.0
_POSE_COLUMNS = ["sample_id", "sequence_id", "x", "y", "z", "roll", "pitch", "yaw"]


@dataclass(frozen=True)
class DatasetLandmarks:
    sample_ids: np.ndarray  # (N,)
    families: np.ndarray  # (N,) family name of each frame
    pixels: np.ndarray  # (N, 2, K, 2) left/right pixel coordinates
    visible: np.ndarray  # (N, 2, K) inside that image and in front of its camera
    valid: np.ndarray  # (N, K) the landmark exists for the frame's family
    hidden: np.ndarray | None = None  # (N, 2, K) covered by something nearer (a depth pass)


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
    depth_columns = ("left_depth_path", "right_depth_path")
    depth_paths = None
    if all(c in table.column_names and table[c].null_count == 0 for c in depth_columns):
        depth_paths = [table[c].to_pylist() for c in depth_columns]
    hidden = None if depth_paths is None else np.zeros((count, 2, size), dtype=bool)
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
        if hidden is not None:
            for side in range(2):
                seen = read_depth(Path(root) / depth_paths[side][i])
                hidden[i, side, :k] = covered(seen, labels.pixels[side], labels.depth[side],
                                              visible[i, side, :k])  # fmt: skip
    return DatasetLandmarks(columns["sample_id"], families, pixels, visible, valid, hidden)


def covered(depth_map: np.ndarray, pixels: np.ndarray, depth: np.ndarray, inside) -> np.ndarray:
    """Which landmarks (inside the image) the depth pass shows something nearer in front of."""
    height, width = depth_map.shape
    col = np.clip(np.floor(pixels[:, 0]).astype(np.int64), 0, width - 1)
    row = np.clip(np.floor(pixels[:, 1]).astype(np.int64), 0, height - 1)
    return np.asarray(inside, dtype=bool) & (depth_map[row, col] < depth - HIDDEN_MARGIN_M)
