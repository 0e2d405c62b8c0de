"""DataModules: batch shapes and dtypes, sequences, splits, and what workers receive."""

import pickle

import numpy as np
import pytest
import torch

from stereo_lightning.data.cache import DataError
from stereo_lightning.data.datamodules import (
    StereoPairDataModule,
    StereoSequenceDataModule,
    images_to_float,
)

from fake_dataset import write_fake_dataset

SIZE = (64, 36)


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    return write_fake_dataset(tmp_path_factory.mktemp("d") / "pairs", name="pairs", size=SIZE)


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    root = tmp_path_factory.mktemp("d") / "seqs"
    return write_fake_dataset(root, name="seqs", kind="sequence", size=SIZE)


def _batches(loader, datamodule):
    return [datamodule.on_after_batch_transfer(batch, 0) for batch in loader]


def test_pair_batches_are_float_nchw_in_unit_range_with_targets_and_ids(pairs):
    datamodule = StereoPairDataModule(str(pairs), dataset_name="pairs", size=SIZE, batch_size=5)
    datamodule.setup("fit")
    batches = _batches(datamodule.train_dataloader(), datamodule)
    assert [len(b["target"]) for b in batches] == [5, 5, 2]
    first = batches[0]
    assert first["image"].shape == (5, 3, 36, 64) and first["image"].dtype == torch.float32
    assert first["image"].is_contiguous(memory_format=torch.channels_last)
    assert 0.0 <= float(first["image"].min()) and float(first["image"].max()) <= 1.0
    assert first["target"].dtype == torch.float32 and first["sample_id"].dtype == torch.int64
    ids = torch.cat([b["sample_id"] for b in batches]).sort().values
    np.testing.assert_array_equal(ids.numpy(), datamodule.datasets["train"].sample_ids)
    val = next(iter(datamodule.val_dataloader()))
    assert val["split"] == "val" and len(val["target"]) == 4


def test_images_follow_their_targets_inside_a_batch(pairs):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4)
    datamodule.setup("fit")
    dataset = datamodule.datasets["train"]
    batch = dataset.__getitems__([7, 2, 9])  # unsorted request, sorted reply
    np.testing.assert_array_equal(batch["sample_id"].numpy(), dataset.sample_ids[[2, 7, 9]])
    np.testing.assert_array_equal(batch["image"][1].numpy(), dataset.images[7])
    np.testing.assert_array_equal(batch["target"][2].numpy(), dataset.labels[9])


def test_sequence_batches_are_n_t_c_h_w(sequences):
    datamodule = StereoSequenceDataModule(str(sequences), frames=4, size=SIZE, batch_size=4)
    datamodule.setup("test")
    batch = _batches(datamodule.test_dataloader(), datamodule)[0]
    assert batch["image"].shape == (3, 4, 3, 36, 64)
    assert batch["target"].shape == (3, 3)


def test_grayscale_gives_one_channel(pairs):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, grayscale=True, batch_size=2)
    datamodule.setup("validate")
    assert datamodule.channels == 1
    assert _batches(datamodule.val_dataloader(), datamodule)[0]["image"].shape == (2, 1, 36, 64)


def test_predict_on_all_splits_covers_every_sample_once(pairs):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, predict_split="all", batch_size=3)
    datamodule.setup("predict")
    loaders = datamodule.predict_dataloader()
    assert [loader.dataset.split for loader in loaders] == ["train", "val", "val_offline", "test"]
    ids = np.concatenate([b["sample_id"].numpy() for loader in loaders for b in loader])
    assert sorted(ids) == list(range(24))


def test_workers_receive_the_path_not_the_pixels(pairs):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4, num_workers=1)
    datamodule.setup("fit")
    dataset = datamodule.datasets["train"]
    _ = dataset.images  # mapped in this process ...
    state = pickle.dumps(dataset)
    assert len(state) < dataset.images.nbytes / 4  # ... but not shipped to workers
    batches = list(datamodule.train_dataloader())
    assert sum(len(b["target"]) for b in batches) == 12


def test_images_to_float_permutes_sequences_too():
    images = torch.arange(2 * 4 * 5 * 6 * 3, dtype=torch.int64).remainder(256).to(torch.uint8)
    images = images.view(2, 4, 5, 6, 3)
    out = images_to_float(images)
    assert out.shape == (2, 4, 3, 5, 6)
    assert float(out[1, 2, 0, 3, 4]) == pytest.approx(int(images[1, 2, 3, 4, 0]) / 255)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"val_split": "validation"}, "val_split 'validation' is not a split"),
        ({"predict_split": "everything"}, "predict_split 'everything' is not one of"),
        ({"batch_size": 0}, "batch_size must be at least 1"),
    ],
)
def test_bad_arguments_are_one_line(pairs, kwargs, match):
    with pytest.raises(DataError, match=match):
        StereoPairDataModule(str(pairs), size=SIZE, **kwargs)


def test_sequences_have_no_offline_validation_split(sequences):
    with pytest.raises(DataError, match="val_offline"):
        StereoSequenceDataModule(str(sequences), val_split="val_offline")
