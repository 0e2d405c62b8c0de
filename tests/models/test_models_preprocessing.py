"""The one preprocessing function shared by training data and the live predictors."""

import numpy as np
import pytest

from stereo_lightning.models.preprocessing import difference_image_uint8, network_input


def pair(height, width, seed=0):
    rng = np.random.default_rng(seed)
    return tuple(rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(2))


def test_difference_is_exact_absolute_per_channel():
    left, right = pair(5, 7)
    expected = np.abs(left.astype(int) - right.astype(int)).astype(np.uint8)
    np.testing.assert_array_equal(difference_image_uint8(left, right), expected)


def test_network_input_is_chw_float_in_unit_range_at_the_requested_size():
    left, right = pair(360, 640)
    x = network_input(left, right, 180, 320)
    assert x.shape == (3, 180, 320) and x.dtype == np.float32
    assert 0.0 <= x.min() and x.max() <= 1.0
    assert x.flags.c_contiguous


def test_halving_is_a_two_by_two_area_average_of_the_difference():
    left, right = pair(36, 64)
    diff = difference_image_uint8(left, right).astype(np.float64)
    box = diff.reshape(18, 2, 32, 2, 3).mean(axis=(1, 3))
    x = network_input(left, right, 18, 32)
    # INTER_AREA rounds to the nearest uint8 level before the /255.
    np.testing.assert_allclose(x.transpose(1, 2, 0) * 255, box, atol=0.5 + 1e-4)


def test_same_size_is_left_unresized():
    left, right = pair(18, 32)
    x = network_input(left, right, 18, 32)
    np.testing.assert_array_equal(
        x, difference_image_uint8(left, right).transpose(2, 0, 1) / np.float32(255)
    )


@pytest.mark.parametrize(
    ("left", "right", "message"),
    [
        (np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8), "differ in size"),
        (np.zeros((4, 4, 3), np.float32), np.zeros((4, 4, 3), np.uint8), "uint8"),
        (np.zeros((4, 4, 4), np.uint8), np.zeros((4, 4, 4), np.uint8), r"H×W×3"),
        ([[0]], np.zeros((4, 4, 3), np.uint8), "numpy array"),
    ],
)
def test_bad_images_fail_in_one_line(left, right, message):
    with pytest.raises(ValueError, match=message):
        network_input(left, right, 2, 2)
