"""Calibration error (stereo_lightning/studio/rig_error.py): the draws, the true rig, the card."""

import numpy as np
import pytest

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import build_card, config_mismatch, write_card
from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig
from stereo_lightning.studio.config import ConfigError, config_from_dict
from stereo_lightning.studio.plan import build_plan
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS, RightCameraError, error_for_sequence

SPREAD = {"roll_deg": 0.5, "pitch_deg": 0.3, "yaw_deg": 0.3, "baseline_scale": 0.02}


def miscalibrated(**right_error):
    return config_from_dict({
        "name": "rig", "seed": 5, "count": 40, "kind": "single",
        "camera": {"resolution": [64, 36], "right_error": right_error},
        "splits": {"train": 30, "test": 10},
    })  # fmt: skip


def test_per_sequence_errors_are_seeded_bounded_and_independent_of_the_others():
    config = miscalibrated(yaw_deg=0.1, per_sequence=SPREAD)
    errors = [error_for_sequence(config.camera.right_error, 5, i) for i in range(200)]
    values = np.array([e.values() for e in errors])
    centre = np.array([0.0, 0.0, 0.1, 1.0])
    half = np.array([SPREAD[k] for k in ("roll_deg", "pitch_deg", "yaw_deg", "baseline_scale")])
    assert (np.abs(values - centre) <= half + 1e-12).all()
    assert (np.abs(values - centre).max(axis=0) > 0.9 * half).all()  # the whole range is used
    assert error_for_sequence(config.camera.right_error, 5, 7) == errors[7]
    assert error_for_sequence(config.camera.right_error, 6, 7) != errors[7]  # another seed


def test_the_plan_writes_each_frames_error_and_the_card_rebuilds_it(tmp_path):
    config = miscalibrated(per_sequence=SPREAD)
    plan = build_plan(config).to_pylist()
    card = build_card(config, None, ["test"])
    write_card(tmp_path, card)
    assert "calibration" in card["degradations"] and card["calibration_error"]["enabled"]
    # The nominal rig's section does not pass the nominal zeros off as the right camera's.
    shown = card["camera"]["right_error"]
    assert shown["true_differs"] and shown["per_sequence_half_width"] == SPREAD
    for row in plan[:10]:
        written = RightCameraError.from_values(row[c] for c in MANIFEST_COLUMNS)
        assert not written.is_nominal
        assert Dataset(tmp_path).true_rig(row["sequence_id"]).right_error == written


def test_the_true_right_camera_turns_about_its_centre_and_moves_along_the_baseline():
    nominal = StereoRig(64, 36, 90.0, 2.0)
    rig = nominal.with_error(RightCameraError(yaw_deg=2.0, baseline_scale=1.1))
    assert np.allclose(rig.centre(LEFT), nominal.centre(LEFT))
    assert np.isclose(np.linalg.norm(rig.centre(LEFT) - rig.centre(RIGHT)), 2.2)
    optical_axis = rig.rotation(RIGHT)[:, 2]  # yaw turns it towards +Y (left)
    assert np.isclose(np.degrees(np.arctan2(optical_axis[1], optical_axis[0])), 2.0)
    point = np.array([15.0, 1.0, -0.5])
    pixels, depth = rig.project(point, RIGHT)
    assert np.allclose(rig.back_project(pixels, depth, RIGHT), point)
    assert np.isclose(rig.disparity(10.0), nominal.disparity(10.0) * 1.1)


def test_a_perfect_rig_is_the_default_and_no_degradation():
    config = miscalibrated()
    card = build_card(config, None, ["test"])
    assert not card["calibration_error"]["enabled"] and "calibration" not in card["degradations"]
    row = build_plan(config).to_pylist()[0]
    assert RightCameraError.from_values(row[c] for c in MANIFEST_COLUMNS).is_nominal


@pytest.mark.parametrize(
    "error, key",
    [
        ({"yaw_deg": 11.0}, "camera.right_error.yaw_deg"),
        ({"per_sequence": {"roll_deg": -0.1}}, "camera.right_error.per_sequence.roll_deg"),
        ({"baseline_scale": 1.6}, "camera.right_error.baseline_scale"),
        ({"per_sequence": {"baseline_scale": 0.6}}, "per_sequence.baseline_scale"),
        ({"yaw": 0.1}, "camera.right_error.yaw"),
    ],
)
def test_an_impossible_calibration_error_names_its_key(error, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        miscalibrated(**error)


def test_a_card_written_before_a_key_existed_still_matches_its_config():
    config = miscalibrated()
    card = build_card(config, None, ["test"])
    del card["config"]["camera"]["right_error"]  # as rendered before calibration error existed
    assert config_mismatch(card, config) is None
    assert config_mismatch(card, miscalibrated(yaw_deg=0.2)) == "camera.right_error.yaw_deg"


def test_a_card_edited_after_rendering_is_refused_by_every_reader(tmp_path):
    import json

    from stereo_lightning.dataset import DatasetError

    write_card(tmp_path, build_card(miscalibrated(), None, ["test"]))
    assert Dataset(tmp_path).card()["digest"].startswith("sha256:")
    card = json.loads((tmp_path / "dataset.json").read_text())
    card["camera"]["baseline_m"] = 2.2  # the images were rendered with 2 m
    (tmp_path / "dataset.json").write_text(json.dumps(card, indent=2))
    with pytest.raises(DatasetError, match="edited after it was written"):
        Dataset(tmp_path).card()
    del card["digest"]  # deleted with it: nothing says the baseline is not the rendered one
    (tmp_path / "dataset.json").write_text(json.dumps(card))
    with pytest.raises(DatasetError, match="has no digest"):
        Dataset(tmp_path).card()
