"""Domain randomisation: per-sample degradations of the train split, in the decoded cache."""

import numpy as np
import pytest
import yaml

from stereo_lightning.data.cache import DataError, load_split_arrays
from stereo_lightning.data.datamodules import StereoPairDataModule, StereoSequenceDataModule
from stereo_lightning.data.randomise import RandomiseError, load_train_degradations
from stereo_lightning.studio.degrade import DegradeError, _check_step, draw_parameters
from stereo_lightning.studio.seeding import generator
from stereo_lightning.testing import write_fake_dataset

NOISE = {"degradations": [{"kind": "sensor_noise", "full_well_e": 0, "read_sigma_dn": [4, 8]}]}


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    return write_fake_dataset(tmp_path_factory.mktemp("r") / "pairs", name="pairs")


def config(tmp_path, body) -> str:
    path = tmp_path / f"d{len(list(tmp_path.glob('d*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(body))
    return str(path)


def test_each_copy_of_each_sample_gets_its_own_draw_and_the_labels_follow(pairs, tmp_path):
    degradations = load_train_degradations(config(tmp_path, NOISE), copies=2)
    clean = load_split_arrays(pairs, "train", size=(64, 36), cache_root=tmp_path / "c")
    noisy = load_split_arrays(
        pairs, "train", size=(64, 36), cache_root=tmp_path / "c", degradations=degradations
    )
    count = len(clean)
    assert len(noisy) == 2 * count
    np.testing.assert_array_equal(noisy.labels, np.tile(clean.labels, (2, 1)))
    np.testing.assert_array_equal(noisy.sample_ids[:count], clean.sample_ids)
    first, second = np.asarray(noisy.images[:count]), np.asarray(noisy.images[count:])
    assert not np.array_equal(first, second)  # two draws
    assert not np.array_equal(first, np.asarray(clean.images))
    # Read noise of 4-8 DN on both images: the difference image's noise is about √2 of that,
    # and the area resize (the renders are 64×36 here: no averaging) keeps it.
    spread = np.std(first.astype(float) - np.asarray(clean.images, dtype=float))
    assert 3 < spread < 12


def test_the_draws_are_the_same_on_a_rebuild_and_change_with_the_config(pairs, tmp_path):
    path = config(tmp_path, NOISE)
    once = load_split_arrays(pairs, "train", size=(64, 36), cache_root=tmp_path / "a",
                             degradations=load_train_degradations(path))  # fmt: skip
    again = load_split_arrays(pairs, "train", size=(64, 36), cache_root=tmp_path / "b",
                              degradations=load_train_degradations(path))  # fmt: skip
    np.testing.assert_array_equal(np.asarray(once.images), np.asarray(again.images))
    other = load_train_degradations(config(tmp_path, {**NOISE, "seed": 99}))
    moved = load_split_arrays(pairs, "train", size=(64, 36), cache_root=tmp_path / "a",
                              degradations=other)  # fmt: skip
    assert moved.cache_dir != once.cache_dir
    assert not np.array_equal(np.asarray(moved.images), np.asarray(once.images))


def test_the_datamodule_degrades_only_the_train_split(pairs, tmp_path):
    module = StereoPairDataModule(
        str(pairs), size=(64, 36), cache_dir=str(tmp_path / "c"),
        train_degradations=config(tmp_path, NOISE), train_degradation_copies=3,
    )  # fmt: skip
    clean = StereoPairDataModule(str(pairs), size=(64, 36), cache_dir=str(tmp_path / "c"))
    assert len(module.arrays("train")) == 3 * len(clean.arrays("train"))
    for split in ("val", "test"):
        np.testing.assert_array_equal(
            np.asarray(module.arrays(split).images), np.asarray(clean.arrays(split).images)
        )


def test_frames_of_a_sequence_share_their_draw(tmp_path):
    root = write_fake_dataset(tmp_path / "seqs", name="seqs", kind="sequence")
    body = {"degradations": [{"kind": "exposure", "gain": [0.2, 0.9]}]}
    module = StereoSequenceDataModule(
        str(root), size=(64, 36), cache_dir=str(tmp_path / "c"),
        train_degradations=config(tmp_path, body),
    )  # fmt: skip
    clean = StereoSequenceDataModule(str(root), size=(64, 36), cache_dir=str(tmp_path / "c"))
    dark = np.asarray(module.arrays("train").images, dtype=float)
    bright = np.asarray(clean.arrays("train").images, dtype=float)
    ratio = dark.sum(axis=(2, 3, 4)) / bright.sum(axis=(2, 3, 4))  # (sequences, frames)
    assert np.all(ratio < 0.99)
    np.testing.assert_allclose(ratio, ratio[:, :1].repeat(ratio.shape[1], 1), rtol=0.05)


def test_a_probability_applies_a_step_to_that_share_of_samples():
    step = _check_step(0, {"kind": "jpeg", "quality": 50, "probability": 0.25})
    applied = [draw_parameters(step, generator(1, i, "t"))["applied"] for i in range(2000)]
    assert 0.22 < np.mean(applied) < 0.28
    with pytest.raises(DegradeError, match="outside"):
        _check_step(0, {"kind": "jpeg", "quality": 50, "probability": 1.5})


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ({"degradations": [{"kind": "haze", "beta_per_m": 0.01}]}, "haze needs the depth pass"),
        ({"degradations": [{"kind": "motion_blur", "exposure_s": 0.01}]}, "give length_px"),
        ({"degradations": [{"kind": "fog"}]}, "unknown degradation"),
    ],
)
def test_bad_train_degradations_are_one_line(tmp_path, body, match):
    with pytest.raises(RandomiseError, match=match):
        load_train_degradations(config(tmp_path, body))


def test_copies_without_degradations_are_refused(pairs):
    with pytest.raises(DataError, match="train_degradation_copies needs train_degradations"):
        StereoPairDataModule(str(pairs), size=(64, 36), train_degradation_copies=2)


def test_an_identity_degradation_leaves_the_cache_as_the_clean_one(pairs, tmp_path):
    # Degraded before the same preprocessing: a step that changes nothing changes no byte.
    body = {"degradations": [{"kind": "exposure", "gain": 1.0, "gamma": 1.0}]}
    identity = load_train_degradations(config(tmp_path, body))
    same = load_split_arrays(pairs, "train", size=(32, 18), cache_root=tmp_path / "c",
                             degradations=identity)  # fmt: skip
    clean = load_split_arrays(pairs, "train", size=(32, 18), cache_root=tmp_path / "c")
    np.testing.assert_array_equal(np.asarray(same.images), np.asarray(clean.images))


def test_the_key_points_train_on_degraded_pairs_with_each_copys_landmarks_its_sources(
    pairs, tmp_path
):
    """The key-point DataModule (both images, landmark labels) takes the same randomisation:
    both images of a training pair degraded, two copies each, every copy labelled with its
    own pair's landmarks; the shipped photometric config loads."""
    from stereo_lightning.data.keypoint_data import KeypointPairDataModule
    from tests.helpers import REPO

    load_train_degradations(REPO / "configs" / "degrade" / "randomise-photometric.yaml")
    cache = str(tmp_path / "c")
    clean = KeypointPairDataModule(str(pairs), size=(64, 36), cache_dir=cache)
    noisy = KeypointPairDataModule(
        str(pairs), size=(64, 36), cache_dir=cache,
        train_degradations=config(tmp_path, NOISE), train_degradation_copies=2,
    )  # fmt: skip
    before, after = clean.split_dataset("train"), noisy.split_dataset("train")
    assert len(after) == 2 * len(before)
    first = before.__getitems__(list(range(len(before))))
    both = after.__getitems__(list(range(len(after))))
    sources = {int(s): i for i, s in enumerate(first["sample_id"].tolist())}
    for j, sample in enumerate(both["sample_id"].tolist()):
        i = sources[int(sample)]
        assert np.array_equal(both["landmarks"][j].numpy(), first["landmarks"][i].numpy())
        assert not np.array_equal(both["image"][j].numpy(), first["image"][i].numpy())
