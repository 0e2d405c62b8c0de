"""The detector-then-landmarks cascade: where its second look falls, and that the landmarks
found in a window are triangulated through that window's rig."""

from types import SimpleNamespace

import numpy as np
import pytest

from stereo_lightning.keypoints.cascade import window_of, zoom_for
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig
from tests.keypoints.test_geometry import perfect_heat_maps

FULL = StereoRig(hfov_deg=70.0, width=640, height=360, baseline_m=2.0)
INPUT = (320, 180)
FAR = (np.array([52.0, 2.0, -1.5]), np.array([2.0, -1.0, 3.0]))


def test_a_window_projects_as_the_whole_image_moved_by_its_origin():
    window = FULL.window((200, 100), (320, 180))
    points = np.array([[30.0, 1.0, -2.0], [45.0, -3.0, 1.0]])
    for side in (LEFT, RIGHT):
        np.testing.assert_allclose(FULL.project(points, side)[0] - window.project(points, side)[0],
                                   [[200, 100], [200, 100]])  # fmt: skip
    assert window.focal_px == pytest.approx(FULL.focal_px)
    with pytest.raises(ValueError, match="not inside"):
        FULL.window((400, 0), (320, 180))


def test_the_zoom_brings_a_far_receiver_as_close_as_the_threshold_and_no_closer():
    assert zoom_for(18.0, 25.0, 2.0) == 1.0  # near: no second look
    assert zoom_for(37.5, 25.0, 2.0) == pytest.approx(1.5)
    assert zoom_for(80.0, 25.0, 2.0) == 2.0  # never upsampled
    assert zoom_for(float("nan"), 25.0, 2.0) == 1.0
    with pytest.raises(ValueError):
        zoom_for(30.0, 25.0, 0.5)


@pytest.mark.parametrize("position", [FAR[0], np.array([45.0, 14.0, 9.0])])
def test_the_window_holds_the_receiver_in_both_views_and_stays_inside(position):
    (c0, r0), (width, height) = window_of(FULL, position, 2.0, INPUT)
    assert (width, height) == INPUT
    assert 0 <= c0 <= FULL.width - width and 0 <= r0 <= FULL.height - height
    _, body = template("a10")
    for side in (LEFT, RIGHT):
        seen = FULL.project(np.asarray(body, float) + position, side)[0]
        inside = (seen[:, 0] >= c0) & (seen[:, 0] <= c0 + width)
        assert inside.mean() > 0.95  # near the image's corner the window moved in, not out
        assert ((seen[:, 1] >= r0) & (seen[:, 1] <= r0 + height)).mean() > 0.95


def coordinate_image() -> np.ndarray:
    """A 640 × 360 image whose pixels say where they are: R, G the column, B the row."""
    rows, cols = np.mgrid[0 : FULL.height, 0 : FULL.width]
    return np.stack([cols % 256, cols // 256, rows], axis=2).astype(np.uint8)


class PerfectNetwork:
    """Heat maps of the landmarks at ``FAR`` as a perfect network finds them in whatever it is
    shown: the whole image (at the input's size) or a window of it, read from its pixels. The
    whole image's landmarks are moved by ``first_shift_px`` at random (a coarse look)."""

    def __init__(self, first_shift_px: float, blind_second: bool = False):
        self.first_shift_px, self.blind_second, self.calls = first_shift_px, blind_second, []
        self.pose = FAR

    def __call__(self, images: np.ndarray):
        import torch

        _, body = template("a10")
        corner = np.round(images[0, :, 0, 0] * 255).astype(int)  # the left crop's first pixel
        c0, r0 = int(corner[0] + 256 * corner[1]), int(corner[2])
        whole = len(self.calls) % 2 == 0  # each pair: the whole image, then its window
        self.calls.append((c0, r0))
        rig = StereoRig(*INPUT, 70.0, 2.0) if whole else FULL.window((c0, r0), INPUT)
        heat, offsets = perfect_heat_maps(rig, *self.pose, np.asarray(body, float))
        offsets = offsets.clone()
        if whole:  # each landmark moved at random in each view, in cells of 4 input pixels
            noise = np.random.default_rng(5).normal(0, self.first_shift_px / 4, offsets.shape[:2])
            offsets += torch.as_tensor(noise, dtype=offsets.dtype)[..., None, None]
        if not whole and self.blind_second:
            heat = torch.full_like(heat, -20.0)
        return heat.numpy(), offsets.numpy()


def first_look(network) -> object:
    from stereo_lightning.inference.pair import KeypointPairPredictor

    stub = SimpleNamespace(input_size=(3, INPUT[1], INPUT[0]), eval=lambda: stub)
    return KeypointPairPredictor(stub, FULL, "a10", run_network=network)


def test_the_second_look_triangulates_through_its_window_and_mends_a_coarse_first():
    from stereo_lightning.inference.cascade import CascadeKeypointPredictor

    image = coordinate_image()
    network = PerfectNetwork(first_shift_px=1.5)
    first = first_look(network)(image, image)
    assert np.linalg.norm(first["position"] - FAR[0]) > 0.3  # the coarse look is far off

    network.calls.clear()
    cascade = CascadeKeypointPredictor(first_look(network))
    aside = (FAR[0] + np.array([4.0, -6.0, 3.0]), FAR[1])  # another window of the same size
    for pose in (FAR, aside):
        network.pose = pose
        found = cascade(image, image)
        assert found["stage"] == "window" and found["zoom"] == 2.0
        assert np.linalg.norm(found["position"] - pose[0]) < 0.05
    assert network.calls[1] != network.calls[3]  # two windows, each through its own rig
    assert "cascade_ms" in found["timings_ms"]


def test_a_second_look_that_finds_nothing_leaves_the_first_answer():
    from stereo_lightning.inference.cascade import CascadeKeypointPredictor

    image = coordinate_image()
    found = CascadeKeypointPredictor(first_look(PerfectNetwork(0.0, blind_second=True)))(
        image, image
    )
    assert found["stage"] == "whole" and not found["low_confidence"]
    assert np.linalg.norm(found["position"] - FAR[0]) < 0.05
