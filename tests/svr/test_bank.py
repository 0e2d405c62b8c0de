"""The HOG + PCA feature bank (svr.bank) and the search pipeline on it."""

from __future__ import annotations

import numpy as np
import pytest

from stereo_lightning.svr.bank import BankedHogPca, HogSetting, build_bank
from stereo_lightning.svr.pipeline import (
    HogFeatures,
    build_pipeline,
    build_search_pipeline,
)
from tests.svr.sphere_set import (
    TINY,
    draw_sphere,
    sphere_positions,
)


def _bank_of_spheres(tmp_path, settings, count=24):
    rng = np.random.default_rng(3)
    grid = sphere_positions(TINY, 2.0)
    images = np.stack(
        [draw_sphere(p, 1.0, TINY, 2.0) for p in grid[rng.choice(len(grid), count, replace=False)]]
    )
    build_bank(images, tmp_path, settings, n_jobs=2)
    return images


def test_bank_look_up_equals_hog_of_the_images(tmp_path):
    settings = [HogSetting(c, 8, 4, k) for c in ("gray", "rgb") for k in (1, 2)]
    images = _bank_of_spheres(tmp_path, settings, count=5)
    rows = np.array([[2], [0], [4]])
    for s in settings:
        params = dict(
            colour=s.colour, cell_size=s.cell_size, bins=s.bins, cells_per_block=s.cells_per_block
        )
        banked = BankedHogPca(bank_dir=str(tmp_path), **params).fit(rows).transform(rows)
        direct = HogFeatures(**params).transform(images[rows[:, 0]])
        np.testing.assert_array_equal(banked, direct)


@pytest.mark.parametrize("variance", [0.5, 0.9, None])
@pytest.mark.parametrize(
    "model",
    [
        {"model__family": "linear"},
        {"model__family": "svr", "model__kernel": "rbf", "model__C": 10.0, "model__tol": 1e-9},
        {"model__family": "svr", "model__kernel": "linear", "model__C": 1.0, "model__tol": 1e-9},
    ],
)
def test_search_pipeline_on_the_bank_predicts_as_the_image_pipeline(tmp_path, variance, model):
    # The search fits through the Gram matrix (dual PCA, or compact coordinates without PCA);
    # the saved model runs on images. libsvm stops within `tol` of the optimum along a path
    # that rounding can change, so the SVRs here converge tightly to compare the features.
    setting = HogSetting("rgb", 8, 5, 2)
    images = _bank_of_spheres(tmp_path, [setting])
    labels = np.random.default_rng(4).normal(size=(len(images), 3)) * 5
    params = {
        "hog__colour": setting.colour,
        "hog__cell_size": setting.cell_size,
        "hog__bins": setting.bins,
        "hog__cells_per_block": setting.cells_per_block,
        "reduce__variance": variance,
        **model,
    }
    fit_rows, new_rows = np.arange(4, 24), np.arange(4)
    on_bank = build_search_pipeline(params, str(tmp_path)).fit(fit_rows[:, None], labels[fit_rows])
    on_images = build_pipeline(params).fit(images[fit_rows], labels[fit_rows])
    bank_pca, image_pca = on_bank.named_steps["features"], on_images.named_steps["reduce"]
    if variance is not None:
        assert bank_pca.projection_.shape[1] == image_pca.components_.shape[0]
    np.testing.assert_allclose(
        on_bank.predict(new_rows[:, None]), on_images.predict(images[new_rows]), atol=1e-6
    )
