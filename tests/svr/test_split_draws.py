"""The SVR's redrawn test splits (stereo_lightning.svr.split_draws)."""

from __future__ import annotations

import numpy as np
import pytest

from stereo_lightning.svr.data import Split
from stereo_lightning.svr.split_draws import READINGS, split_draws
from tests.svr.sphere_set import TINY, draw_sphere, sphere_positions

PARAMS = {"hog__bins": 4, "hog__cell_size": 8, "hog__cells_per_block": 1, "hog__colour": "rgb",
          "reduce__variance": None, "model__family": "svr", "model__kernel": "rbf",
          "model__C": 10.0}  # fmt: skip


def sphere_splits(labels: np.ndarray) -> list[Split]:
    images = np.stack([draw_sphere(p, -1.0, TINY, 2.0) for p in labels])
    ids = np.arange(len(labels))
    thirds = np.array_split(ids, 3)
    return [Split(images[i], labels[i].astype(np.float32), ids[i]) for i in thirds]


@pytest.fixture(scope="module")
def positions() -> np.ndarray:
    return sphere_positions(TINY, radius=2.0)


def test_each_draw_is_scored_under_every_reading_and_reruns_alike(positions):
    splits = sphere_splits(positions)
    found = split_draws(splits, PARAMS, test_size=6, draws=5)
    assert found.readings.shape == (5, len(READINGS)) and found.test_size == 6
    np.testing.assert_array_equal(found.readings, split_draws(splits, PARAMS, 6, 5).readings)
    euclidean, pooled, axis_mean = found.readings.T
    np.testing.assert_allclose(pooled, euclidean / np.sqrt(3), rtol=1e-9)
    assert np.all(axis_mean <= pooled + 1e-12)  # a mean of roots is at most the root of the mean
    assert len(np.unique(euclidean)) == 5  # each draw tests other positions


def test_images_that_carry_the_position_score_far_better_than_shuffled_labels(positions):
    shuffled = np.random.default_rng(3).permutation(positions)
    true = split_draws(sphere_splits(positions), PARAMS, 6, 8)
    # The same images, each labelled with another's position: nothing in them to learn.
    wrong = split_draws([Split(s.images, w.labels, s.sample_ids) for s, w in
                         zip(sphere_splits(positions), sphere_splits(shuffled), strict=True)],
                        PARAMS, 6, 8)  # fmt: skip
    # (64 × 36 images leave the ball a few pixels wide: 7.3 against 16.2 m when written.)
    assert true.quantile("rmse_m", 0.5) < 0.6 * wrong.quantile("rmse_m", 0.5)
    assert 0.0 <= true.share_within("rmse_m", true.quantile("rmse_m", 0.5)) <= 1.0


def test_a_test_split_must_leave_rows_to_train_on(positions):
    splits = sphere_splits(positions)
    with pytest.raises(ValueError, match="test split"):
        split_draws(splits, PARAMS, test_size=len(positions), draws=2)
    with pytest.raises(ValueError, match="draws"):
        split_draws(splits, PARAMS, test_size=4, draws=0)
