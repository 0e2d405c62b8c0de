"""One image's landmarks to a pose, where the other image does not see the receiver."""

import numpy as np

from stereo_lightning.keypoints.estimator import KeypointGeometry
from stereo_lightning.keypoints.geometry import project_landmarks, refine_pose
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.keypoints.one_view import fit_one_view, level_one_view_start
from stereo_lightning.studio.camera import StereoRig

RIG = StereoRig(hfov_deg=70.0, width=320, height=180, baseline_m=2.0)
FAR = (np.array([45.0, 6.0, -12.0]), np.array([2.0, -1.5, 3.0]))


def far_pair(noise_px=0.3, seed=0):
    _, body = template("a10")
    body = np.asarray(body, dtype=float)
    labels = project_landmarks(RIG, *FAR, body)
    assert labels.inside.all()
    pixels = labels.pixels + np.random.default_rng(seed).normal(0, noise_px, labels.pixels.shape)
    return body, pixels, np.full((2, len(body)), 1.0)


def hide_right_image(pixels, seed=1):
    """The right image's detections where the boom hides the receiver: confident peaks on
    whatever is there, scattered over the boom's fairing, and five landmarks that peek out
    beside it, each peak a few pixels off."""
    hidden = pixels.copy()
    rng = np.random.default_rng(seed)
    hidden[1, 5:] = rng.uniform([120.0, 140.0], [200.0, 175.0], size=(len(pixels[1]) - 5, 2))
    hidden[1, :5, 0] += 3.0
    return hidden


def test_the_level_start_places_an_unturned_template_exactly_from_one_image():
    body, _, sigma = far_pair()
    level = project_landmarks(RIG, FAR[0], np.zeros(3), body)
    every = np.ones(len(body), dtype=bool)
    for side in (0, 1):
        start = level_one_view_start(RIG, body, level.pixels[side], sigma[side], every, side)
        np.testing.assert_allclose(start.position, FAR[0], atol=1e-6)


def test_one_image_fixes_the_pose_and_its_sigma_is_wider_in_depth_than_two():
    """Without the disparity the depth comes from the template's apparent size: the fit finds
    the pose within its σ, and that σ is wider along the line of sight than the stereo fit's
    from the same detections."""
    body, pixels, sigma = far_pair()
    every = np.ones(len(body), dtype=bool)
    stereo_start = level_one_view_start(RIG, body, pixels[0], sigma[0], every, 0)
    stereo = refine_pose(RIG, body, pixels, sigma, every, stereo_start)
    for side in (0, 1):
        alone = fit_one_view(RIG, body, pixels, sigma, every, side)
        assert alone.used == len(body)
        error = alone.position - FAR[0]
        assert np.all(np.abs(error) < 3 * alone.sigma_m)
        assert alone.sigma_m[0] > 1.2 * stereo.sigma_m[0]
    assert fit_one_view(RIG, body, pixels, sigma, np.arange(len(body)) < 4, 0) is None


def test_a_pose_hidden_from_one_camera_is_answered_from_the_image_that_sees_it():
    """The stereo consensus keeps the few landmarks that happen to agree and lands metres
    off; the left image alone explains every landmark, so it answers, within its σ."""
    body, pixels, sigma = far_pair()
    hidden = hide_right_image(pixels)
    confidence = np.ones((1, 2, len(body)))
    geometry = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4)
    found = geometry.fit_detections(hidden[None], confidence, sigma[None])
    assert found["images"][0] == 1 and found["used"][0] == len(body)
    stereo_only = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4, one_image=None)
    stereo = stereo_only.fit_detections(hidden[None], confidence, sigma[None])
    assert stereo["images"][0] == 2 and np.linalg.norm(stereo["position"][0] - FAR[0]) > 5.0
    error = found["position"][0] - FAR[0]
    assert np.linalg.norm(error) < 1.0 and np.all(np.abs(error) < 3 * found["sigma"][0])
    # Seen whole in both, the stereo fit stands.
    clean = geometry.fit_detections(pixels[None], confidence, sigma[None])
    assert clean["images"][0] == 2 and np.linalg.norm(clean["position"][0] - FAR[0]) < 0.3


def test_a_receiver_out_of_one_frame_is_answered_from_the_other():
    body, pixels, sigma = far_pair()
    confidence = np.ones((1, 2, len(body)))
    confidence[0, 0] = 0.02  # the left image does not see it at all: no stereo fit
    geometry = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4)
    found = geometry.fit_detections(pixels[None], confidence, sigma[None])
    assert found["images"][0] == 1 and found["used"][0] == len(body)
    assert np.linalg.norm(found["position"][0] - FAR[0]) < 1.0
    confidence[0, 1] = 0.02  # neither: the fallback, flagged
    none = geometry.fit_detections(pixels[None], confidence, sigma[None])
    assert none["images"][0] == 0 and none["low_confidence"][0]
