"""HOG features (svr.hog) against scikit-image."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.feature import hog as skimage_hog

from stereo_lightning.svr.hog import LUMA_WEIGHTS, image_hog
from tests.svr.sphere_set import (
    draw_sphere,
)


@pytest.mark.parametrize("colour", ["gray", "rgb"])
def test_hog_equals_skimage_for_every_grid_setting(colour):
    rng = np.random.default_rng(1)
    image = draw_sphere((20.0, 3.0, -1.0), 1.0, (163, 90), 3.0)
    image = np.clip(image + rng.integers(-20, 20, image.shape), 0, 255).astype(np.uint8)
    settings = [(c, b, k) for c in (8, 16) for b in (4, 5, 9) for k in (1, 2, 3)]
    ours = image_hog(image, colour, settings)
    for cell, bins, block in settings:
        kwargs = dict(
            orientations=bins, pixels_per_cell=(cell, cell), cells_per_block=(block, block)
        )
        if colour == "gray":
            reference = skimage_hog(image.astype(np.float64) @ LUMA_WEIGHTS, **kwargs)
        else:
            reference = skimage_hog(image, channel_axis=-1, **kwargs)
        assert ours[cell, bins, block].shape == reference.shape
        np.testing.assert_allclose(ours[cell, bins, block], reference, atol=1e-6)
