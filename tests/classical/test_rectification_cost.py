"""``python -m stereo_lightning.classical.rectification_cost`` and the inverse warp it uses."""

import json

import cv2
import numpy as np
import pytest

from stereo_lightning.classical.rectification_cost import CONDITIONS, main
from stereo_lightning.classical.rig_correction import (
    from_nominal_orientation,
    scaled_rig,
    to_nominal_orientation,
)
from stereo_lightning.studio.camera import RIGHT, StereoRig
from stereo_lightning.studio.rig_error import RightCameraError
from stereo_lightning.testing import write_card_only, write_fake_dataset
from stereo_lightning.testing.fake_dataset import SINGLE_SPLITS
from tests.helpers import miscalibrated_copy

RIG = StereoRig(320, 180, 70.0, 2.0)
TURN = RightCameraError(roll_deg=0.5, pitch_deg=-0.3, yaw_deg=0.3)


def spot(centre_px, size=(180, 320)) -> np.ndarray:
    """A Gaussian spot whose centre is at continuous pixel coordinates (camera.py's)."""
    rows, cols = np.mgrid[: size[0], : size[1]] + 0.5
    u, v = centre_px
    return (255 * np.exp(-((cols - u) ** 2 + (rows - v) ** 2) / (2 * 2.0**2))).astype(np.float32)


def centroid(image: np.ndarray) -> np.ndarray:
    rows, cols = np.mgrid[: image.shape[0], : image.shape[1]] + 0.5
    return np.array([(image * cols).sum(), (image * rows).sum()]) / image.sum()


def test_the_inverse_warp_puts_a_point_where_the_turned_camera_sees_it():
    point = np.array([[16.0, 1.5, -0.8]])
    nominal_px = scaled_rig(RIG, TURN).project(point, RIGHT)[0][0]
    turned_px = RIG.with_error(TURN).project(point, RIGHT)[0][0]
    assert np.linalg.norm(turned_px - nominal_px) > 1.0  # the turn moves it by pixels
    moved = from_nominal_orientation(RIG, TURN, spot(nominal_px))
    assert np.allclose(centroid(moved), turned_px, atol=0.02)


def test_there_and_back_returns_the_image_on_its_own_grid_interpolated_twice():
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (180, 320)).astype(np.float32), (0, 0), 1.5)
    back = to_nominal_orientation(RIG, TURN, from_nominal_orientation(RIG, TURN, texture))
    inner = (slice(10, -10), slice(10, -10))
    away = from_nominal_orientation(RIG, TURN, texture)
    assert np.abs(back - texture)[inner].mean() < 0.2 * np.abs(away - texture)[inner].mean()
    assert from_nominal_orientation(RIG, RightCameraError(), texture) is texture


@pytest.fixture
def clean(tmp_path):
    return write_fake_dataset(tmp_path / "clean", name="fake-rect", size=(64, 36))


def test_writes_every_condition_and_a_drift_that_is_not_in_the_pixels_costs_only_told(
    clean, tmp_path, capsys
):
    drifted = miscalibrated_copy(clean, tmp_path / "drifted", yaw_deg=0.4)
    out = tmp_path / "report"
    args = ["--data", str(clean), "--drifted", str(drifted), "--limit", "3", "--out", str(out)]
    assert main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["pairs"] == 3 and list(report["conditions"]) == list(CONDITIONS)
    rows = report["conditions"]
    # The copy's pixels are the clean ones: assuming the nominal rig is scoring the clean set
    # again, while being told of a turn that is not there warps the right image away.
    assert rows["drifted, nominal rig"] == rows["clean"]
    assert rows["drifted, told the true rig"]["rmse_cm"] != pytest.approx(rows["clean"]["rmse_cm"])
    assert sum(t["pairs"] for t in report["by_drift_tercile"]) == 3
    assert "| drifted, told the true rig |" in (out / "report.md").read_text()
    assert "| clean |" in capsys.readouterr().out
    # A partial render of the same plan (a shard, say) picks the pairs scored.
    part = write_fake_dataset(tmp_path / "part", splits={**SINGLE_SPLITS, "test": 2})
    assert main([*args, "--only-pairs-of", str(part)]) == 0
    assert json.loads((out / "report.json").read_text())["pairs"] == 2


def test_a_prefilter_blurs_both_images_of_every_condition_and_is_checked(clean, tmp_path, capsys):
    import stereo_lightning.classical.rectification_cost as cost

    drifted = miscalibrated_copy(clean, tmp_path / "drifted", yaw_deg=0.4)
    out = tmp_path / "report"
    args = ["--data", str(clean), "--drifted", str(drifted), "--limit", "2", "--out", str(out)]
    assert main([*args, "--prefilter-sigma", "1.5"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["prefilter_sigma_px"] == 1.5
    assert "both images blurred by σ 1.5 px" in (out / "report.md").read_text()
    spot = np.zeros((9, 9, 3), np.uint8)
    spot[4, 4] = 255
    blurred = cost.prefiltered(spot, 1.5)
    assert blurred[4, 4, 0] < 255 and blurred[4, 6, 0] > 0 and cost.prefiltered(spot, 0) is spot
    assert main([*args, "--prefilter-sigma", "-1"]) == 2
    assert "--prefilter-sigma must be at least 0" in capsys.readouterr().err


def other_poses(path, claimed_seed=None):
    """A drifted set of another seed's poses; its card may claim the clean set's seed."""
    drifted = miscalibrated_copy(write_fake_dataset(path.parent / "other", seed=99), path)
    if claimed_seed is not None:
        card = json.loads((drifted / "dataset.json").read_text())
        card["seed"] = claimed_seed
        write_card_only(drifted, card)
    return drifted


@pytest.mark.parametrize(
    "make_drifted, message",
    [
        (lambda clean, path: miscalibrated_copy(clean, path, yaw_deg=0.0), "no calibration error"),
        (lambda clean, path: other_poses(path), "not a re-render"),
        (lambda clean, path: other_poses(path, claimed_seed=0), "another plan's poses"),
    ],
)
def test_refuses_a_set_that_is_not_a_drifted_render_of_the_same_poses(
    clean, tmp_path, capsys, make_drifted, message
):
    drifted = make_drifted(clean, tmp_path / "drifted")
    out = tmp_path / "report"
    code = main(["--data", str(clean), "--drifted", str(drifted), "--out", str(out)])
    assert code == 2
    error = capsys.readouterr().err.strip()
    assert message in error and "\n" not in error
    assert not out.exists()
