"""scripts/icp_bias_sources.py: the slopes it reports, the depth pass's cloud, its refusals."""

import numpy as np

from stereo_lightning.classical.pipeline import ClassicalEstimator, CloudParams
from stereo_lightning.studio.camera import LEFT, StereoRig
from stereo_lightning.studio.model_cloud import receiver_cloud
from stereo_lightning.testing import write_fake_dataset
from tests.helpers import load_script

sources = load_script("scripts/icp_bias_sources.py")


def test_a_lateral_scale_is_reported_as_its_slope_and_a_strayed_fit_is_left_out():
    rng = np.random.default_rng(0)
    truths = np.c_[rng.uniform(12, 20, 30), rng.uniform(-6, 6, 30), rng.uniform(-4, 6, 30)]
    errors = np.c_[np.full(30, 0.02), 0.007 * truths[:, 1], 0.005 * truths[:, 2]]
    errors[0] = [3.0, 2.0, 1.0]  # a wrong surface, metres off: not the bias
    line = sources.summary("sensed", list(truths), list(errors), [-0.012] * 30)
    assert "29 of 30 fits" in line
    assert "+0.70 cm per m of y" in line and "+0.50 cm per m of z" in line
    assert "depth +2.0 cm" in line and "-1.20 cm from the model's" in line


def test_the_depth_pass_cloud_is_the_depth_maps_points_off_the_boom_within_range():
    rig = StereoRig(64, 36, 70.0, 2.0)
    estimator = ClassicalEstimator(rig, receiver_cloud(2000), cloud=CloudParams(far_m=30.0),
                                   boom_dilate_px=1)  # fmt: skip
    depth = np.full((36, 64), 1000.0, dtype=np.float32)  # the ground, beyond far_m
    depth[10:20, 20:40] = 15.0
    points = sources.depth_cloud(estimator, depth, np.random.default_rng(0))
    boom = estimator.boom_masks()[0][10:20, 20:40]
    assert len(points) == (~boom).sum() > 0
    pixels, found = rig.project(points, LEFT)
    np.testing.assert_allclose(found, 15.0)
    assert (pixels[:, 0] > 20).all() and (pixels[:, 0] < 40).all()


def test_a_set_without_the_split_or_too_few_pairs_is_one_line(tmp_path, capsys):
    data = write_fake_dataset(tmp_path / "data", name="fake-sources", size=(64, 36))
    assert sources.main(["--data", str(data), "--split", "holdout"]) == 2
    assert "no rows in split 'holdout'" in capsys.readouterr().err
    assert sources.main(["--data", str(data), "--pairs", "2"]) == 2
    assert "at least 3" in capsys.readouterr().err
