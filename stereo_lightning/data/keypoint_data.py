"""Pairs for the stereo key-point model: both images (not their difference) and where each
landmark of the receiver lands in each, from the dataset's poses and rigs."""

from __future__ import annotations

import numpy as np
import torch

from stereo_lightning.data.cache import DataError
from stereo_lightning.data.datamodules import MemmapSplit, StereoPairDataModule


class LandmarkSplit(MemmapSplit):
    """A cached split whose batches also hold ``landmarks`` (N, 2, K, 2): pixels in the
    network's input size, for the left and right image, and ``landmark_visible`` (N, 2, K)."""

    def __init__(self, arrays, split, rows, pixels: np.ndarray, visible: np.ndarray,
                 family_index: np.ndarray | None = None):  # fmt: skip
        super().__init__(arrays, split, rows)
        self.pixels = np.ascontiguousarray(pixels, dtype=np.float32)
        self.visible = np.ascontiguousarray(visible)
        count = len(self.pixels)
        index = np.zeros(count, np.int64) if family_index is None else family_index
        self.family_index = np.ascontiguousarray(index, dtype=np.int64)

    def __getitems__(self, indices) -> dict:
        batch = super().__getitems__(indices)
        order = np.sort(np.asarray(indices, dtype=np.int64))
        batch["landmarks"] = torch.from_numpy(self.pixels[order])
        batch["landmark_visible"] = torch.from_numpy(self.visible[order])
        batch["family_index"] = torch.from_numpy(self.family_index[order])  # into .families
        return batch


RIGS = ("nominal", "true")


class KeypointPairDataModule(StereoPairDataModule):
    """StereoPairDataModule with ``view="pair"`` and landmark labels (docs/keypoints.md).
    Mirroring is refused: it would swap the cameras, and with them the rig the labels use.
    ``rig``: what predictions triangulate through, the dataset's nominal rig (what a real
    system assumes) or each pair's ``true`` one (its recorded calibration error: the model
    told the drifted rig, as ``classical --rig true`` is)."""

    def __init__(
        self, root: str, view: str = "pair", mirror: bool = False, rig: str = "nominal", **kwargs
    ):
        if view != "pair":
            raise DataError(f"the key-point model takes view 'pair', not {view!r}")
        if mirror:
            raise DataError("mirror: not for the key-point model (it would swap the cameras)")
        if rig not in RIGS:
            raise DataError(f"rig must be one of {', '.join(RIGS)}, not {rig!r}")
        super().__init__(root, view=view, mirror=False, **kwargs)
        self.triangulation_rig = rig
        self._errors: dict[int, tuple] | None = None
        self._families: list[str] | None = None

    def pair_rigs(self, sample_ids) -> list | None:
        """Each pair's true rig (``rig="true"``), or None (every pair: the nominal rig)."""
        if self.triangulation_rig == "nominal":
            return None
        from stereo_lightning.dataset import Dataset
        from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS, RightCameraError

        dataset = Dataset(self.root)
        if self._errors is None:
            table = dataset.manifest(["sample_id", *MANIFEST_COLUMNS]).to_pydict()
            self._errors = {
                int(sample): tuple(table[c][i] for c in MANIFEST_COLUMNS)
                for i, sample in enumerate(table["sample_id"])
            }
        nominal = dataset.rig()
        return [
            nominal.with_error(RightCameraError.from_values(self._errors[int(s)]))
            for s in sample_ids
        ]

    def rig(self):
        """The dataset's nominal rig (native resolution): what predictions triangulate with."""
        from stereo_lightning.dataset import Dataset

        return Dataset(self.root).rig()

    def rotation_noise_deg(self) -> float | None:
        """The dataset's per-axis attitude spread (``sampling.rotation_noise_deg``): a fit
        turned beyond it is flagged low-confidence."""
        from stereo_lightning.dataset import Dataset
        from stereo_lightning.dataset.card import rotation_noise_deg

        return rotation_noise_deg(Dataset(self.root).card())

    def split_dataset(self, split: str) -> MemmapSplit:
        from stereo_lightning.dataset import Dataset
        from stereo_lightning.keypoints.labels import dataset_landmarks

        base = super().split_dataset(split)
        found = dataset_landmarks(self.root, split)
        index = {int(s): i for i, s in enumerate(found.sample_ids.tolist())}
        missing = [int(s) for s in base.sample_ids if int(s) not in index]
        if missing:
            raise DataError(f"{self.root}: no pose for sample {missing[0]} of split {split!r}")
        order = np.array([index[int(s)] for s in base.sample_ids], dtype=np.int64)
        native = Dataset(self.root).resolution() or self.size
        scale = np.array([self.size[0] / native[0], self.size[1] / native[1]])
        pixels = found.pixels[order] * scale  # corner-origin pixels scale with the image
        visible = found.visible[order] & found.valid[order][:, None, :]
        names = self.families()
        family_index = np.array([names.index(f) for f in found.families[order]], dtype=np.int64)
        return LandmarkSplit(self.arrays(split), split, base.rows, pixels, visible, family_index)

    def families(self) -> list[str]:
        """The receiver families of the dataset's frames, sorted (a batch's ``family_index``
        indexes this list)."""
        if self._families is None:  # read once: every split and the task ask for it
            from stereo_lightning.dataset import Dataset
            from stereo_lightning.keypoints.labels import DEFAULT_FAMILY

            table = Dataset(self.root).manifest()
            column = "receiver_family"
            found = table[column].to_pylist() if column in table.column_names else []
            self._families = sorted({f or DEFAULT_FAMILY for f in found} or {DEFAULT_FAMILY})
        return list(self._families)
