"""Training on two renders of the same poses (``train_alternate``)."""

import shutil

import cv2
import numpy as np
import pytest
import torch

from stereo_lightning.data.cache import DataError
from stereo_lightning.data.datamodules import StereoPairDataModule
from stereo_lightning.data.keypoint_data import KeypointPairDataModule
from stereo_lightning.testing import record_frames, write_fake_dataset

SIZE = (64, 36)


class FakeTrainer:
    training = True


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """A dataset, and the same poses 'rendered otherwise': every image at half the light."""
    base = tmp_path_factory.mktemp("alt")
    main = write_fake_dataset(base / "main", name="pairs")
    other = base / "other"
    shutil.copytree(main, other)
    for path in (other / "images").rglob("*.png"):
        cv2.imwrite(str(path), cv2.imread(str(path)) // 2)
    record_frames(other)  # as the other render wrote them
    return main, other


def batch_of(datamodule, count=12):
    return datamodule.datasets["train"].__getitems__(range(count))


def test_each_training_sample_takes_its_image_from_either_render(renders):
    main, other = renders
    plain = StereoPairDataModule(str(main), size=SIZE, view="pair")
    plain.setup("fit")
    alone = StereoPairDataModule(str(other), size=SIZE, view="pair")
    alone.setup("fit")
    mixed = StereoPairDataModule(str(main), size=SIZE, view="pair", train_alternate=str(other))
    mixed.setup("fit")
    mixed.trainer = FakeTrainer()
    raw = batch_of(mixed)
    torch.manual_seed(0)
    swapped = mixed.alternate.swap(raw["image"], raw["sample_id"])
    from_main = [torch.equal(swapped[i], raw["image"][i]) for i in range(12)]
    theirs = {int(s): i for i, s in enumerate(alone.datasets["train"].sample_ids)}
    for i, sample in enumerate(raw["sample_id"].tolist()):
        if not from_main[i]:  # the other render's image of the same sample, not any other
            expected = alone.datasets["train"].images[theirs[sample]]
            np.testing.assert_array_equal(swapped[i].numpy(), expected)
    assert 0 < sum(from_main) < 12
    torch.testing.assert_close(raw["target"], batch_of(plain)["target"])  # labels untouched


def test_only_training_batches_take_the_other_render(renders):
    main, other = renders
    every = StereoPairDataModule(
        str(main), size=SIZE, train_alternate=str(other), train_alternate_share=1.0
    )
    every.setup("fit")
    every.trainer = FakeTrainer()
    raw = batch_of(every)
    FakeTrainer.training = False
    try:
        kept = every.on_after_batch_transfer({**raw, "image": raw["image"].clone()}, 0)
    finally:
        FakeTrainer.training = True
    trained = every.on_after_batch_transfer({**raw, "image": raw["image"].clone()}, 0)
    plain = StereoPairDataModule(str(main), size=SIZE)
    plain.setup("fit")
    plain.trainer = FakeTrainer()
    clean = plain.on_after_batch_transfer(batch_of(plain), 0)
    torch.testing.assert_close(kept["image"], clean["image"])
    assert not torch.equal(trained["image"], clean["image"])


def test_the_key_point_module_keeps_its_landmarks_with_the_other_render(renders):
    main, other = renders
    plain = KeypointPairDataModule(str(main), size=SIZE)
    plain.setup("fit")
    mixed = KeypointPairDataModule(str(main), size=SIZE, train_alternate=str(other))
    mixed.setup("fit")
    assert mixed.alternate is not None
    torch.testing.assert_close(batch_of(mixed)["landmarks"], batch_of(plain)["landmarks"])


def test_an_alternate_of_other_poses_or_fewer_samples_is_refused(renders, tmp_path):
    main, _ = renders
    strangers = write_fake_dataset(tmp_path / "strangers", name="pairs", seed=5)
    with pytest.raises(DataError, match=r"labels differ .* another plan's poses"):
        StereoPairDataModule(str(main), size=SIZE, train_alternate=str(strangers)).setup("fit")
    fewer = write_fake_dataset(tmp_path / "fewer", name="pairs", splits={"train": 4, "val": 2})
    with pytest.raises(DataError, match=r"no train sample .* missing"):
        StereoPairDataModule(str(main), size=SIZE, train_alternate=str(fewer)).setup("fit")
    with pytest.raises(DataError, match="not a dataset"):
        StereoPairDataModule(str(main), size=SIZE, train_alternate=str(tmp_path)).setup("fit")
    with pytest.raises(DataError, match=r"train_alternate_share must lie in \(0, 1\]"):
        StereoPairDataModule(str(main), train_alternate=str(main), train_alternate_share=0)


def test_a_randomised_fit_is_randomised_whichever_render_a_sample_takes(renders, tmp_path):
    import yaml

    main, other = renders
    noise = tmp_path / "noise.yaml"
    noise.write_text(yaml.safe_dump({"degradations": [
        {"kind": "sensor_noise", "full_well_e": 0, "read_sigma_dn": [4, 8]}]}))  # fmt: skip
    clean = StereoPairDataModule(str(main), size=SIZE, train_alternate=str(other))
    clean.setup("fit")
    noisy = StereoPairDataModule(
        str(main), size=SIZE, train_alternate=str(other), train_degradations=str(noise)
    )
    noisy.setup("fit")
    plain, degraded = clean.alternate.split.images, noisy.alternate.split.images
    assert plain.shape == degraded.shape and not np.array_equal(plain, degraded)
    spread = np.std(np.asarray(degraded, float) - np.asarray(plain, float))
    assert 3 < spread < 12  # the draws' read noise, as on the main render
