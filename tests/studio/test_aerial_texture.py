"""The procedural aerial tile: deterministic, seedable, periodic, varied, a valid PNG."""

import numpy as np
import pytest
from PIL import Image

from stereo_lightning.studio import aerial_texture
from stereo_lightning.studio.aerial_texture import aerial_image, cached_aerial_png, write_png

SIZE, MPP = 256, 16.0  # a small tile at a coarse scale still has fields, roads and a river


@pytest.fixture(scope="module")
def tile():
    return aerial_image(7, SIZE, MPP)


def test_same_seed_same_pixels_other_seed_other_pixels(tile):
    assert tile.shape == (SIZE, SIZE, 3) and tile.dtype == np.uint8
    assert np.array_equal(tile, aerial_image(7, SIZE, MPP))
    assert np.abs(tile.astype(int) - aerial_image(8, SIZE, MPP).astype(int)).mean() > 10


def test_tile_wraps_without_a_seam(tile):
    # The step across the wrap-around edge is no larger than the step between inner columns.
    image = tile.astype(float)
    inner = np.abs(np.diff(image, axis=1)).mean()
    seam = np.abs(image[:, 0] - image[:, -1]).mean()
    assert seam < 2.0 * inner
    inner_rows = np.abs(np.diff(image, axis=0)).mean()
    assert np.abs(image[0] - image[-1]).mean() < 2.0 * inner_rows


def test_tile_looks_like_farmland_not_noise(tile):
    image = tile.astype(float)
    # Many distinct field colours, mostly greens and browns (green >= blue), some water/roads.
    greenish = (image[..., 1] >= image[..., 2]).mean()
    assert greenish > 0.7
    # Regions, not noise: neighbours differ far less than the same pixels shuffled would
    # (at 16 m a pixel, most neighbours share a field); the whole tile is varied.
    neighbours = np.abs(np.diff(image, axis=1)).mean()
    shuffled = np.random.default_rng(0).permutation(image.reshape(-1, 3)).reshape(image.shape)
    assert neighbours < 0.6 * np.abs(np.diff(shuffled, axis=1)).mean()
    assert image.std(axis=(0, 1)).min() > 10


def test_png_round_trips_and_the_cache_is_reused(tmp_path, tile):
    path = tmp_path / "tile.png"
    write_png(path, tile)
    assert np.array_equal(np.asarray(Image.open(path)), tile)
    cached = cached_aerial_png(tmp_path, 7, SIZE, MPP)
    assert np.array_equal(np.asarray(Image.open(cached)), tile)
    stamp = cached.stat().st_mtime_ns
    assert cached_aerial_png(tmp_path, 7, SIZE, MPP) == cached
    assert cached.stat().st_mtime_ns == stamp, "a cached tile is not drawn again"
    assert f"v{aerial_texture.GENERATOR_VERSION}" in cached.name


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="size_px"):
        aerial_image(1, size_px=8)
    with pytest.raises(ValueError, match="H, W, 3"):
        write_png("/tmp/unused.png", np.zeros((4, 4), np.uint8))
