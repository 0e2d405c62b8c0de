"""The procedural receiver families (stereo_lightning/studio/receivers.py) and mixing them."""

import numpy as np
import pytest

from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.config import ConfigError, config_from_dict
from stereo_lightning.studio.model_cloud import receiver_cloud
from stereo_lightning.studio.plan import build_plan
from stereo_lightning.studio.receivers import FAMILIES
from stereo_lightning.studio.samplers import RECEIVER_GROUPS, visibility_for

REQUIRED_POINTS = {name for names in RECEIVER_GROUPS.values() for name in names}
SIZES = {"a10": (16.26, 17.53, 4.47), "fighter": (15.0, 9.96, 4.8), "transport": (20.6, 25.0, 6.9)}


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_a_family_is_centred_on_its_label_point_and_has_the_samplers_key_points(name):
    family = FAMILIES[name]
    lo, hi = family.bounding_box()
    assert np.allclose((lo + hi) / 2, 0.0, atol=1e-9)  # the label point is the box's centre
    assert np.allclose(hi - lo, SIZES[name], atol=0.01)
    assert REQUIRED_POINTS <= set(family.key_points)
    for point in family.key_points.values():
        assert (point >= lo - 1e-9).all() and (point <= hi + 1e-9).all()
    nose = family.key_points["nose"]
    assert nose[0] == pytest.approx(lo[0])  # the nose is the foremost point (faces −X)


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_a_family_is_mirror_symmetric_as_mirroring_assumes(name):
    vertices = np.concatenate([part.mesh()[0] for part in FAMILIES[name].parts])
    mirrored = vertices * [1.0, -1.0, 1.0]
    # Every mirrored vertex has a vertex of the body at the same place.
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(vertices).query(mirrored)
    assert distance.max() < 1e-6


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_a_familys_cloud_covers_its_own_body(name):
    cloud = receiver_cloud(count=3000, family=name)
    lo, hi = FAMILIES[name].bounding_box()
    assert (cloud.points >= lo - 1e-6).all() and (cloud.points <= hi + 1e-6).all()
    assert np.allclose(cloud.points.min(axis=0), lo, atol=0.5)
    assert np.allclose(cloud.points.max(axis=0), hi, atol=0.5)


def mixed(families, count=90, **extra):
    return config_from_dict({
        "name": "mixed", "seed": 4, "count": count, "camera": {"resolution": [320, 180]},
        "splits": {"train": count - 10, "test": 10},
        "scene": {"receiver": {"families": families}}, **extra,
    })  # fmt: skip


@pytest.mark.parametrize("kind", ["single", "sequence"])
def test_a_mixed_dataset_draws_every_family_and_places_each_visibly(kind):
    config = mixed(["a10", "fighter", "transport"], kind=kind)
    rows = build_plan(config).to_pylist()
    drawn = {row["receiver_family"] for row in rows}
    assert drawn == {"a10", "fighter", "transport"}
    rig = StereoRig(320, 180, 90.0, 2.0)
    visibility = {name: visibility_for(config, rig, name) for name in drawn}
    from stereo_lightning.studio.camera import rotation_matrix

    for row in rows:
        position = np.array([[row["x"], row["y"], row["z"]]])
        rotation = rotation_matrix(row["roll"], row["pitch"], row["yaw"])
        assert visibility[row["receiver_family"]].visible(position, rotation).all()
    sequences = {}
    for row in rows:
        sequences.setdefault(row["sequence_id"], set()).add(row["receiver_family"])
    assert all(len(names) == 1 for names in sequences.values())  # one aircraft per sequence


def test_mixing_families_changes_only_the_sequences_that_drew_another_aircraft():
    """The family has its own random stream: a mixed set keeps the single-family set's
    rotations and splits, and its A-10 sequences keep their positions too."""
    alone = build_plan(mixed(["a10"])).to_pylist()
    mix = build_plan(mixed(["a10", "fighter"])).to_pylist()
    assert {r["receiver_family"] for r in alone} == {"a10"}
    for one, other in zip(alone, mix, strict=True):
        assert (one["roll"], one["pitch"], one["yaw"]) == (
            other["roll"],
            other["pitch"],
            other["yaw"],
        )
        assert one["split"] == other["split"]
        if other["receiver_family"] == "a10":
            assert (one["x"], one["y"], one["z"]) == (other["x"], other["y"], other["z"])
    assert any(r["receiver_family"] == "fighter" for r in mix)


@pytest.mark.parametrize("families", [[], ["a10", "a10"], ["tanker"]])
def test_an_unknown_or_repeated_family_names_the_key(families):
    with pytest.raises(ConfigError, match=r"scene\.receiver\.families"):
        mixed(families)


def test_sgbm_and_icp_align_each_row_to_its_own_familys_cloud(tmp_path):
    from stereo_lightning.classical.cli import model_cloud_for
    from stereo_lightning.studio.model_cloud import load_cloud

    card = {"config": {"scene": {"receiver": {"families": ["a10", "fighter"]}}}}
    fighter = model_cloud_for(tmp_path, card, "fighter")
    assert (tmp_path / "receiver_points-fighter.npy").is_file()
    assert np.allclose(load_cloud(tmp_path / "receiver_points-fighter.npy").points, fighter.points)
    span = fighter.points[:, 1].max() - fighter.points[:, 1].min()
    assert span == pytest.approx(9.96, abs=0.5)  # the fighter's, not the A-10's 17.5 m
    a10 = model_cloud_for(tmp_path, card, "a10")
    assert a10.points[:, 1].max() - a10.points[:, 1].min() == pytest.approx(17.53, abs=0.5)
