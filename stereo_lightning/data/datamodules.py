"""DataModules over the studio's Parquet manifests, served from the uint8 memmap cache.

Why it is fast: a batch is one fancy-index of the memmap with sorted indices (`__getitems__`),
not `batch_size` item reads stitched by a collate function; workers receive only the memmap's
path and numpy arrays. Images stay uint8 NHWC until they are on the device, where
`on_after_batch_transfer` makes them float in [0, 1] — four times less to copy, and the permuted
NHWC tensor is already channels_last in memory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lightning.pytorch import LightningDataModule
from lightning.pytorch.trainer.states import TrainerFn
from torch.utils.data import DataLoader, Dataset

from stereo_lightning.data.alternate import AlternateRenders
from stereo_lightning.data.cache import DataError, SplitArrays, load_split_arrays
from stereo_lightning.data.randomise import RandomiseError, load_train_degradations
from stereo_lightning.studio.splits import train_subset

ALL_SPLITS = "all"


class MemmapSplit(Dataset):
    """One cached split. Items are dicts: image (uint8, H×W×C or T×H×W×C), target (3,)
    float32 metres, attitude (3,) roll, pitch, yaw in degrees, sample_id, and the split's
    name."""

    def __init__(self, arrays: SplitArrays, split: str, rows: np.ndarray | None = None):
        """``rows``: sorted indices of the cached samples to serve (default: all of them)."""
        self.images_path = arrays.images_path
        self.rows = None if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
        keep = slice(None) if rows is None else self.rows
        self.labels = np.ascontiguousarray(arrays.labels[keep], dtype=np.float32)
        self.attitudes = np.ascontiguousarray(arrays.attitudes[keep], dtype=np.float32)
        self.sample_ids = np.ascontiguousarray(arrays.sample_ids[keep], dtype=np.int64)
        self.split = split
        self._images: np.ndarray | None = None

    @property
    def images(self) -> np.ndarray:
        if self._images is None:  # opened lazily, so each worker maps the file itself
            self._images = np.load(self.images_path, mmap_mode="r")
        return self._images

    def __getstate__(self) -> dict:
        # A pickled memmap would carry its data; a worker gets the path and maps it.
        return {**self.__dict__, "_images": None}

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, index: int) -> dict:
        return self.__getitems__([index])

    def __getitems__(self, indices) -> dict:
        # Sorted indices read the file front to back; order inside a batch does not matter.
        order = np.sort(np.asarray(indices, dtype=np.int64))
        stored = order if self.rows is None else self.rows[order]
        return {
            "image": torch.from_numpy(self.images[stored]),
            "target": torch.from_numpy(self.labels[order]),
            "sample_id": torch.from_numpy(self.sample_ids[order]),
            "attitude": torch.from_numpy(self.attitudes[order]),
            "split": self.split,
        }


def _batch_as_is(batch: dict) -> dict:
    """The dataset already returns whole batches (module-level so workers can pickle it)."""
    return batch


def mirror_left_right(images: torch.Tensor, targets: torch.Tensor, flip: torch.Tensor):
    """Mirror the samples where ``flip`` is set: the world seen in a mirror through the
    plane y = 0. Both cameras swap places and both images flip left–right, and |L − R| is
    symmetric in L and R, so the difference image simply flips; the position maps to
    (x, −y, z). Exact for a receiver and boom that are mirror-symmetric about their own
    vertical plane (the procedural A-10 and the boom are); the ground texture and the
    renderer's lighting are mirrored too, which changes nothing the label depends on."""
    shape = (-1,) + (1,) * (images.dim() - 1)
    images = torch.where(flip.view(shape), images.flip(-1), images)
    sign = torch.ones_like(targets)
    sign[:, 1] = torch.where(flip, -1.0, 1.0).to(targets.dtype)
    return images, targets * sign


def mirror_attitudes(attitudes: torch.Tensor, flip: torch.Tensor) -> torch.Tensor:
    """The attitude seen in the same mirror: M·R·M with M = diag(1, −1, 1) turns
    Rz(yaw) Ry(pitch) Rx(roll) into Rz(−yaw) Ry(pitch) Rx(−roll)."""
    sign = torch.ones_like(attitudes)
    negate = torch.where(flip, -1.0, 1.0).to(attitudes.dtype)
    sign[:, 0], sign[:, 2] = negate, negate
    return attitudes * sign


def images_to_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, C) → float32 (..., C, H, W) in [0, 1]; a view permute, so a 4-D batch
    comes out channels_last in memory."""
    dims = images.dim()
    order = (*range(dims - 3), dims - 1, dims - 3, dims - 2)
    return images.permute(*order).float().div_(255.0)


class BaseDataModule(LightningDataModule):
    """Shared loading for the stereo datasets: which splits, which size, how to batch.

    Args:
        root: dataset folder (holding manifest/ and dataset.json).
        dataset_name: when given, the manifest must record this name.
        size: (W, H) the images are resized to: the model's input size.
        view: "diff" (|L − R|, the thesis's input), "left", "right" or "pair" (both images,
            stacked on channels: the key-point model's input).
        grayscale: one channel instead of three.
        batch_size: samples per batch (per device under DDP).
        num_workers: DataLoader worker processes; 0 (load in the training process) is fastest
            on few cores because a batch is one memmap slice.
        decode_workers: threads that decode PNGs while a cache is built (default: all cores).
        train_split, val_split, test_split: manifest splits used by fit/validate/test.
        predict_split: a split name, several comma-separated ("val,test": the test split and
            the one σ is calibrated on), or "all" for every split of the manifest.
        train_fraction: train on this fixed random fraction of the train split (learning
            curves); validation and test splits are always whole. Smaller fractions are
            subsets of larger ones.
        mirror: augment training batches by mirroring half of the samples left–right, with
            y → −y (see ``mirror_left_right``); off in the thesis's recipe.
        train_degradations: a degradation config (the degrade command's format) drawn per
            training sample: domain randomisation (``stereo_lightning.data.randomise``); the
            validation and test splits stay clean. Off in the thesis's recipe.
        train_degradation_copies: draws per training sample (the train split grows as many
            times over).
        train_alternate: a dataset of the same poses rendered another way (e.g. with Cycles:
            the same config's seed, count and splits, ``render.only_split: train``); each
            training sample takes its image from it with probability
            ``train_alternate_share`` (``stereo_lightning.data.alternate``). Labels, landmarks
            and rig stay the main dataset's, and are checked to be the alternate's too;
            ``train_degradations`` apply to both renders.
        cache_dir: where the decoded cache is kept (default ``<root>/cache``, or a folder under
            ~/.cache/stereo_lightning when the dataset is read-only).
    """

    frames = 1
    known_splits: tuple[str, ...] = ()

    def __init__(
        self,
        root: str,
        dataset_name: str | None = None,
        size: tuple[int, int] = (320, 180),
        view: str = "diff",
        grayscale: bool = False,
        batch_size: int = 16,
        num_workers: int = 0,
        decode_workers: int | None = None,
        train_split: str = "train",
        val_split: str = "val",
        test_split: str = "test",
        predict_split: str = "test",
        train_fraction: float = 1.0,
        mirror: bool = False,
        train_degradations: str | None = None,
        train_degradation_copies: int = 1,
        train_alternate: str | None = None,
        train_alternate_share: float = 0.5,
        cache_dir: str | None = None,
    ):
        super().__init__()
        self.save_hyperparameters()
        for name, split in (
            ("train_split", train_split),
            ("val_split", val_split),
            ("test_split", test_split),
        ):
            if split not in self.known_splits:
                raise DataError(
                    f"{name} {split!r} is not a split of {type(self).__name__} "
                    f"({', '.join(self.known_splits)})"
                )
        named = [] if predict_split == ALL_SPLITS else predict_split.split(",")
        unknown = [name for name in named if name not in self.known_splits]
        if unknown or (predict_split != ALL_SPLITS and not named):
            raise DataError(
                f"predict_split {predict_split!r} is not one of "
                f"{', '.join((*self.known_splits, ALL_SPLITS))} (or several, comma-separated)"
            )
        if batch_size < 1:
            raise DataError(f"batch_size must be at least 1, got {batch_size}")
        if not 0 < train_fraction <= 1:
            raise DataError(f"train_fraction must be in (0, 1], got {train_fraction}")
        self.train_fraction = float(train_fraction)
        self.mirror = bool(mirror)
        self.train_degradations = None
        if train_degradations is not None:
            try:
                self.train_degradations = load_train_degradations(
                    train_degradations, train_degradation_copies
                )
            except RandomiseError as error:
                raise DataError(str(error)) from None
        elif train_degradation_copies != 1:
            raise DataError("train_degradation_copies needs train_degradations")
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.train_alternate = None if train_alternate is None else Path(train_alternate)
        self.train_alternate_share = float(train_alternate_share)
        self.alternate: AlternateRenders | None = None
        if self.train_alternate is not None and not 0 < self.train_alternate_share <= 1:
            raise DataError(
                f"train_alternate_share must lie in (0, 1], got {train_alternate_share}"
            )
        self.root = Path(root)
        self.dataset_name = dataset_name
        self.size = (int(size[0]), int(size[1]))
        self.view = view
        self.grayscale = grayscale
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.decode_workers = decode_workers
        self.train_split, self.val_split, self.test_split = train_split, val_split, test_split
        self.predict_split = predict_split
        self.datasets: dict[str, MemmapSplit] = {}

    @property
    def channels(self) -> int:
        return (1 if self.grayscale else 3) * (2 if self.view == "pair" else 1)

    def arrays(self, split: str) -> SplitArrays:
        """The cached arrays of one split (built on first use)."""
        return load_split_arrays(
            self.root,
            split,
            size=self.size,
            view=self.view,
            grayscale=self.grayscale,
            frames=self.frames,
            dataset_name=self.dataset_name,
            workers=self.decode_workers,
            cache_root=self.cache_dir,
            degradations=self.train_degradations if split == self.train_split else None,
            **self.cache_options(),
        )

    def cache_options(self) -> dict:
        """Extra arguments of load_split_arrays for this kind of data."""
        return {}

    def split_dataset(self, split: str) -> MemmapSplit:
        arrays = self.arrays(split)
        rows = train_subset(len(arrays), self.train_fraction) if split == self.train_split else None
        return MemmapSplit(arrays, split, rows)

    def target_statistics(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis mean and standard deviation (metres, float64) of the train split's
        targets: what a task standardises its targets with. Only the train split is read, so
        validation and test data never shape the model."""
        from stereo_lightning.models.scaling import target_statistics

        return target_statistics(self.split_dataset(self.train_split).labels)

    def splits_for(self, stage: str | None) -> list[str]:
        if stage in ("fit", TrainerFn.FITTING):
            return [self.train_split, self.val_split]
        if stage in ("validate", TrainerFn.VALIDATING):
            return [self.val_split]
        if stage in ("test", TrainerFn.TESTING):
            return [self.test_split]
        if stage in ("predict", TrainerFn.PREDICTING):
            return self.predict_splits()
        return [self.train_split, self.val_split, self.test_split]

    def predict_splits(self) -> list[str]:
        if self.predict_split != ALL_SPLITS:
            return self.predict_split.split(",")
        from stereo_lightning.dataset import Dataset

        manifest = Dataset(self.root).manifest(["split"], dataset_name=self.dataset_name)
        present = set(manifest["split"].to_pylist())
        return [s for s in self.known_splits if s in present]

    def prepare_data(self) -> None:
        # Runs once per node before setup: build every cache the coming stage needs, so DDP
        # ranks only open finished ones.
        stage = self.trainer.state.fn if self.trainer is not None else None
        for split in self.splits_for(stage):
            self.arrays(split)
        if self.train_alternate is not None and self.train_split in self.splits_for(stage):
            self.alternate_arrays()

    def setup(self, stage: str) -> None:
        for split in self.splits_for(stage):
            if split not in self.datasets:
                self.datasets[split] = self.split_dataset(split)
        scored = {"fit": self.val_split, "validate": self.val_split, "test": self.test_split}
        split = scored.get(str(getattr(stage, "value", stage)))
        if split is not None and len(self.datasets[split]) == 1:
            # R² (and a spread) of one sample is undefined: torchmetrics would end the run in
            # a traceback at the first validation, after the summary.
            raise DataError(
                f"{self.root}: the {split} split holds one sample; scoring it needs at least two"
            )
        if self.train_split in self.datasets and self.train_alternate and self.alternate is None:
            self.alternate = self.alternate_renders(self.datasets[self.train_split])

    def alternate_renders(self, train: MemmapSplit) -> AlternateRenders:
        """The alternate render's train split, cached as the main one is, checked to hold the
        same poses as ``train``."""
        other = MemmapSplit(self.alternate_arrays(), self.train_split)
        renders = AlternateRenders(other, self.train_alternate_share)
        renders.check_same_poses(train.sample_ids, train.labels, self.train_alternate)
        return renders

    def alternate_arrays(self) -> SplitArrays:
        """The alternate render's train split, decoded as the main one and given the same
        ``train_degradations`` (the same draws per sample: one seed, one plan), so that a
        randomised fit is randomised whichever render a sample takes; into its own cache."""
        alternate = self.train_alternate
        if not (alternate / "dataset.json").is_file():
            raise DataError(f"train_alternate {alternate}: not a dataset (no dataset.json)")
        return load_split_arrays(
            alternate, self.train_split, size=self.size, view=self.view,
            grayscale=self.grayscale, frames=self.frames, workers=self.decode_workers,
            degradations=self.train_degradations, **self.cache_options(),
        )  # fmt: skip

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        if split not in self.datasets:
            self.datasets[split] = self.split_dataset(split)
        return DataLoader(
            self.datasets[split],
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            collate_fn=_batch_as_is,
            persistent_workers=self.num_workers > 0,
            pin_memory=torch.cuda.is_available(),
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_split, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_split, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_split, shuffle=False)

    def predict_dataloader(self) -> list[DataLoader]:
        return [self._loader(split, shuffle=False) for split in self.predict_splits()]

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        training = self.trainer is not None and self.trainer.training
        if self.alternate is not None and training and batch["image"].dtype == torch.uint8:
            batch["image"] = self.alternate.swap(batch["image"], batch["sample_id"])
        if batch["image"].dtype == torch.uint8:
            batch["image"] = images_to_float(batch["image"])
        if self.mirror and training:
            flip = torch.rand(len(batch["target"]), device=batch["target"].device) < 0.5
            batch["image"], batch["target"] = mirror_left_right(
                batch["image"], batch["target"], flip
            )
            if "attitude" in batch:
                batch["attitude"] = mirror_attitudes(batch["attitude"], flip)
        return batch


class StereoPairDataModule(BaseDataModule):
    """Single stereo pairs (the cnn-* datasets): batches of (N, C, H, W) difference images."""

    frames = 1
    known_splits = ("train", "val", "val_offline", "test", "holdout")

    def __init__(self, root: str, last_frame_only: bool = False, **kwargs):
        """``last_frame_only``: on a sequence dataset, one pair per sequence, its last frame
        (the pair a CNN-LSTM's answer is scored on: "CNN on the last frame")."""
        self.last_frame_only = bool(last_frame_only)
        super().__init__(root, **kwargs)

    def cache_options(self) -> dict:
        return {"last_frame_only": True} if self.last_frame_only else {}


class StereoSequenceDataModule(BaseDataModule):
    """Sequences of `frames` pairs (the rnn-* datasets), grouped by sequence_id in
    frame_index order: batches of (N, T, C, H, W); the target is the last frame's position."""

    known_splits = ("train", "val", "test")

    def __init__(self, root: str, frames: int = 4, **kwargs):
        if frames < 2:
            raise DataError(f"frames must be at least 2 for sequences, got {frames}")
        self.frames = frames
        super().__init__(root, **kwargs)
