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
from stereo_lightning.testing import write_fake_dataset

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
    two = StereoPairDataModule(str(pairs), size=SIZE, predict_split="val,test", batch_size=3)
    two.setup("predict")
    assert [loader.dataset.split for loader in two.predict_dataloader()] == ["val", "test"]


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
        ({"predict_split": "val,tset"}, "predict_split 'val,tset' is not one of"),
        ({"batch_size": 0}, "batch_size must be at least 1"),
    ],
)
def test_bad_arguments_are_one_line(pairs, kwargs, match):
    with pytest.raises(DataError, match=match):
        StereoPairDataModule(str(pairs), size=SIZE, **kwargs)


def test_sequences_have_no_offline_validation_split(sequences):
    with pytest.raises(DataError, match="val_offline"):
        StereoSequenceDataModule(str(sequences), val_split="val_offline")


def test_train_fractions_are_fixed_nested_subsets_and_shape_the_statistics(pairs):
    from stereo_lightning.data.datamodules import train_subset

    quarter, half = train_subset(100, 0.25), train_subset(100, 0.5)
    assert len(quarter) == 25 and len(half) == 50 and set(quarter) <= set(half)
    np.testing.assert_array_equal(quarter, train_subset(100, 0.25))
    assert train_subset(100, 1.0) is None

    whole = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4)
    part = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4, train_fraction=0.5)
    whole.setup("fit"), part.setup("fit")
    train = part.datasets["train"]
    assert len(train) == 6 and len(part.datasets["val"]) == len(whole.datasets["val"])
    rows = train_subset(12, 0.5)
    np.testing.assert_array_equal(train.sample_ids, whole.datasets["train"].sample_ids[rows])
    batch = train.__getitems__([0, 1])
    np.testing.assert_array_equal(
        batch["image"][1].numpy(), whole.datasets["train"].images[rows[1]]
    )
    np.testing.assert_allclose(part.target_statistics()[0], train.labels.mean(axis=0), rtol=1e-5)


def test_mirroring_flips_the_image_and_negates_y_only_where_asked():
    from stereo_lightning.data.datamodules import mirror_left_right

    images = torch.arange(2 * 3 * 2 * 4, dtype=torch.float32).reshape(2, 3, 2, 4)
    targets = torch.tensor([[15.0, 2.0, -1.0], [13.0, -3.0, 0.5]])
    flipped, new_targets = mirror_left_right(images, targets, torch.tensor([True, False]))
    torch.testing.assert_close(flipped[0], images[0].flip(-1))
    torch.testing.assert_close(flipped[1], images[1])
    torch.testing.assert_close(new_targets, torch.tensor([[15.0, -2.0, -1.0], [13.0, -3.0, 0.5]]))


def test_mirroring_applies_to_training_batches_only(pairs):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=12, mirror=True)
    datamodule.setup("fit")
    raw = datamodule.datasets["train"].__getitems__(range(12))

    class FakeTrainer:
        training = False

    datamodule.trainer = FakeTrainer()
    same = datamodule.on_after_batch_transfer({**raw, "target": raw["target"].clone()}, 0)
    torch.testing.assert_close(same["target"], raw["target"])
    FakeTrainer.training = True
    torch.manual_seed(0)
    batch = datamodule.on_after_batch_transfer({**raw, "target": raw["target"].clone()}, 0)
    flipped = batch["target"][:, 1] != raw["target"][:, 1]
    assert 0 < int(flipped.sum()) < 12
    torch.testing.assert_close(batch["target"][:, 1].abs(), raw["target"][:, 1].abs())


def test_last_frame_only_gives_one_pair_per_sequence(sequences):
    datamodule = StereoPairDataModule(
        str(sequences), size=SIZE, batch_size=4, last_frame_only=True, predict_split="test"
    )
    datamodule.setup("predict")
    last = datamodule.datasets["test"]
    sequence = StereoSequenceDataModule(str(sequences), size=SIZE, batch_size=4)
    sequence.setup("test")
    windows = sequence.datasets["test"]
    np.testing.assert_array_equal(np.sort(last.sample_ids), np.sort(windows.sample_ids))
    order = np.argsort(last.sample_ids)
    np.testing.assert_array_equal(
        last.images[order], windows.images[np.argsort(windows.sample_ids), -1]
    )
    with pytest.raises(DataError, match="last_frame_only"):
        from stereo_lightning.data.cache import load_split_arrays

        load_split_arrays(sequences, "test", size=SIZE, frames=4, last_frame_only=True)


def test_a_scored_split_of_one_sample_is_refused_in_one_line(tmp_path):
    one = write_fake_dataset(tmp_path / "one", name="one", size=SIZE,
                             splits={"train": 3, "val": 1, "test": 1})  # fmt: skip
    datamodule = StereoPairDataModule(str(one), size=SIZE, batch_size=2)
    for stage, split in (("fit", "val"), ("validate", "val"), ("test", "test")):
        with pytest.raises(DataError, match=f"the {split} split holds one sample"):
            datamodule.setup(stage)
    datamodule.setup("predict")  # predicting scores nothing: one sample is fine
