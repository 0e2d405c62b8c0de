"""The SVR baseline (thesis chapter II) on generated sphere-like data in the real layout."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from skimage.feature import hog as skimage_hog
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.compose import TransformedTargetRegressor
from sklearn.decomposition import PCA
from sklearn.linear_model import LinearRegression
from sklearn.multioutput import MultiOutputRegressor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR

from stereo_lightning.dataset.frame_records import append_frame
from stereo_lightning.dataset.manifest import schema_for
from stereo_lightning.evaluation.cli import main as evaluate
from stereo_lightning.evaluation.metrics import euclidean_rmse
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.svr.bank import BankedHogPca, HogSetting, build_bank
from stereo_lightning.svr.cli import main
from stereo_lightning.svr.hog import LUMA_WEIGHTS, image_hog
from stereo_lightning.svr.pipeline import (
    HogFeatures,
    OptionalPca,
    PositionRegressor,
    build_pipeline,
    build_search_pipeline,
)
from stereo_lightning.svr.runs import load_bundle
from stereo_lightning.svr.search import halving_min_resources, rmse_scorer
from stereo_lightning.tasks.callbacks import PredictionWriter
from stereo_lightning.testing import manifest_row, write_card_only, write_manifest
from tests.helpers import pickle_payload

REPO = Path(__file__).resolve().parents[2]
SPHERE_RADIUS_M = 1.0
HFOV_DEG = 52.5  # a 1 m sphere's field for ~229 grid points (configs/render/sphere.yaml: 4 m, 63°)
TINY = (64, 36)


def focal_px(width: int) -> float:
    return width / 2 / np.tan(np.radians(HFOV_DEG) / 2)


# --- a sphere-like dataset: the sphere set's rig, a red ball on the thesis's 4 m grid ---


def sphere_positions(size: tuple[int, int], radius: float = SPHERE_RADIUS_M) -> np.ndarray:
    """Thesis 2.2.1: x = 20, 24, …, 44 m; on each plane y and z sweep in 4 m steps from the
    lowest whole metre at which the ball is whole in both cameras (y = ±1 m)."""
    width, height = size
    focal = focal_px(width)
    positions = []
    for x in range(20, 45, 4):
        r_px = focal * radius / x
        half_y = (width / 2 - r_px) * x / focal - 1.0  # the baseline narrows the common field
        half_z = (height / 2 - r_px) * x / focal
        for z in np.arange(np.ceil(-half_z), half_z + 1e-9, 4.0):
            for y in np.arange(np.ceil(-half_y), half_y + 1e-9, 4.0):
                positions.append((x, y, z))
    return np.array(positions, dtype=np.float64)


def draw_sphere(position, camera_y: float, size: tuple[int, int], radius: float) -> np.ndarray:
    """RGB uint8: a shaded red disc with an anti-aliased rim on a grey-blue background."""
    width, height = size
    focal = focal_px(width)
    x, y, z = position
    u = width / 2 - focal * (y - camera_y) / x
    v = height / 2 - focal * z / x
    r_px = focal * radius / x
    rows, cols = np.mgrid[0:height, 0:width] + 0.5
    distance = np.hypot(cols - u, rows - v)
    coverage = np.clip(r_px - distance + 0.5, 0.0, 1.0)[..., None]
    shade = np.sqrt(np.clip(1 - (distance / max(r_px, 1e-6)) ** 2, 0, 1))[..., None]
    ball = np.array([200.0, 12.0, 10.0]) * (0.45 + 0.55 * shade)
    background = np.array([70.0, 90.0, 120.0])
    return np.round(coverage * ball + (1 - coverage) * background).astype(np.uint8)


def write_sphere_dataset(
    root: Path,
    count: int,
    size: tuple[int, int] = TINY,
    radius: float = SPHERE_RADIUS_M,
    seed: int = 0,
    splits: tuple[str, ...] = ("train", "holdout", "test"),
    name: str = "sphere",
) -> Path:
    """`count` positions drawn from the grid; 10 % test, 10 % holdout, the rest train."""
    rng = np.random.default_rng(seed)
    grid = sphere_positions(size, radius)
    positions = grid[np.sort(rng.choice(len(grid), size=min(count, len(grid)), replace=False))]
    n = len(positions)
    n_small = max(2, round(0.1 * n))
    labels = np.array(
        [splits[0]] * (n - 2 * n_small) + [splits[1]] * n_small + [splits[2]] * n_small
    )
    rng.shuffle(labels)
    rows = {field: [] for field in schema_for(name).names}
    for sample_id, (position, split) in enumerate(zip(positions, labels, strict=True)):
        paths = []
        for side, camera_y in (("left", 1.0), ("right", -1.0)):
            rel = f"images/{sample_id:05d}_{side}.png"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            image = draw_sphere(position, camera_y, size, radius)
            cv2.imwrite(str(root / rel), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            paths.append(rel)
        append_frame(root, paths)
        values = manifest_row(sample_id, split, position, paths)
        for field, value in values.items():
            rows[field].append(value)
    write_manifest(root, pa.Table.from_pydict(rows, schema=schema_for(name)), shards=1)
    card = {"name": name, "camera": StereoRig(*size, HFOV_DEG, 2.0).card()}
    write_card_only(root, card)
    return root


@pytest.fixture(scope="module")
def sphere_set(tmp_path_factory) -> Path:
    return write_sphere_dataset(tmp_path_factory.mktemp("sphere"), count=60, radius=2.0)


TINY_GRID = [
    "--cells",
    "8",
    "--bins",
    "5",
    "--blocks",
    "1,2",
    "--pca",
    "none,0.9",
    "--C",
    "30",
    "--kernels",
    "rbf",
    "--jobs",
    "1",
]


# --- HOG ------------------------------------------------------------------------------------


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


def test_wide_pca_and_least_squares_equal_scikit_learn():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(30, 400)) * np.linspace(5, 0.1, 400)
    y, new = rng.normal(size=(30, 3)), rng.normal(size=(6, 400))
    for variance in (0.5, 0.9):
        ours, theirs = OptionalPca(variance).fit(X), PCA(variance, svd_solver="full").fit(X)
        assert ours.components_.shape == theirs.components_.shape
        np.testing.assert_allclose(
            np.abs(ours.transform(new)), np.abs(theirs.transform(new)), atol=1e-9
        )
    ours = PositionRegressor(family="linear").fit(X, y)
    np.testing.assert_allclose(
        ours.predict(new), LinearRegression().fit(X, y).predict(new), atol=1e-9
    )
    np.testing.assert_allclose(ours.predict(X), y, atol=1e-9)  # wide: it interpolates


def test_target_scaling_keeps_predictions_in_metres():
    # Labels in the sphere set's ranges (x 20-44 m, y ±20 m, z ±12 m) on HOG-like features.
    rng = np.random.default_rng(6)
    labels = np.column_stack(
        [rng.uniform(20, 44, 80), rng.uniform(-20, 20, 80), rng.uniform(-12, 12, 80)]
    )
    features = np.tanh(labels @ rng.normal(size=(3, 12)) / 30) * 0.2 + rng.normal(0, 1e-3, (80, 12))
    train, new = slice(0, 60), slice(60, 80)
    tight = dict(C=10.0, tol=1e-10)  # libsvm's stopping point moves with rounding otherwise
    for kernel in ("rbf", "linear"):
        ours = PositionRegressor("svr", kernel, **tight).fit(features[train], labels[train])
        predicted = ours.predict(features[new])
        # In metres, near the truth: far better than predicting the mean of each axis.
        assert euclidean_rmse(labels[new], predicted) < 0.5 * euclidean_rmse(
            labels[new], np.broadcast_to(labels[train].mean(axis=0), predicted.shape)
        )
        # The same model in centimetres predicts 100x: C and epsilon see standardised targets.
        in_cm = PositionRegressor("svr", kernel, **tight).fit(features[train], 100 * labels[train])
        np.testing.assert_allclose(in_cm.predict(features[new]), 100 * predicted, rtol=1e-9)
        # scikit-learn's own target scaler and gamma="scale", on the centred features.
        centred = features - features[train].mean(axis=0)
        scale = np.sqrt(np.mean(np.sum(centred[train] ** 2, axis=1)))
        inputs = centred if kernel == "rbf" else centred / scale
        reference = TransformedTargetRegressor(
            MultiOutputRegressor(SVR(kernel=kernel, gamma="scale", **tight)),
            transformer=StandardScaler(),
        ).fit(inputs[train], labels[train])
        np.testing.assert_allclose(predicted, reference.predict(inputs[new]), atol=1e-9)


def test_libsvm_iterations_are_bounded_and_a_capped_fit_still_predicts():
    # libsvm can cycle at the optimum of a rank-deficient kernel without meeting tol; the
    # bound stops it, and the fit says which axes it stopped.
    rng = np.random.default_rng(8)
    features = rng.normal(size=(40, 4))
    labels = features @ rng.normal(size=(4, 3)) * 10 + 30
    free = PositionRegressor("svr", "linear", C=30.0).fit(features, labels)
    capped = PositionRegressor("svr", "linear", C=30.0, max_iter=3).fit(features, labels)
    assert not any(free.capped_) and all(capped.capped_)
    assert np.all(np.isfinite(capped.predict(features)))


# --- search mechanics -----------------------------------------------------------------------


def test_halving_starts_small_enough_that_the_last_round_uses_all_samples():
    # 183 train samples (229 - 2 x 10 %), the full grid: rounds of 20, 60 and 180 samples.
    assert halving_min_resources(183, 1296, 3) == 20
    # Few candidates: they, not the samples, limit the rounds.
    assert halving_min_resources(183, 3, 3) == 61


def test_the_search_without_callback_contexts_equals_scikit_learns():
    # The search drops scikit-learn 1.9's per-fit callback contexts (their pickling grew with
    # the square of the fits); it must still choose and score as HalvingGridSearchCV does.
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import KFold

    from stereo_lightning.svr import search

    rng = np.random.default_rng(7)
    X = rng.normal(size=(90, 5))
    y = X @ rng.normal(size=5) + rng.normal(0, 0.5, 90)
    grid = {"alpha": [0.01, 0.1, 1.0, 10.0, 100.0, 1000.0], "fit_intercept": [True, False]}
    results = []
    for kind in (search._HalvingGridSearch, search.HalvingGridSearchCV):
        found = kind(
            Ridge(),
            grid,
            factor=2,
            cv=KFold(5, shuffle=True, random_state=0),
            random_state=0,
            n_jobs=2,
        ).fit(X, y)
        results.append(found)
    ours, theirs = results
    assert ours.best_params_ == theirs.best_params_
    assert ours.cv_results_["params"] == theirs.cv_results_["params"]
    np.testing.assert_array_equal(
        ours.cv_results_["mean_test_score"], theirs.cv_results_["mean_test_score"]
    )


def test_the_search_scores_by_the_negative_euclidean_rmse():
    # The scorer is docs/thesis.md §6's RMSE, negated (tests/evaluation/test_evaluation.py
    # checks its numbers).
    class Known(RegressorMixin, BaseEstimator):
        def predict(self, rows):
            return np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])

    assert rmse_scorer(Known(), np.zeros((2, 1)), np.zeros((2, 3))) == pytest.approx(
        -np.sqrt(25 / 2)
    )


# --- the command line, end to end -----------------------------------------------------------


def test_fit_reports_saves_and_the_model_reloads_to_predict_the_same(sphere_set, tmp_path):
    run = tmp_path / "run"
    assert main(["fit", "--data", str(sphere_set), "--out", str(run), *TINY_GRID]) == 0
    report = json.loads((run / "report.json").read_text())
    assert report["view"] == "left" and report["size"] == list(TINY)
    assert report["candidates"] == 2 * 2 * 2 * 2  # colours x blocks x PCA x (SVR + linear)
    top = report["top_candidates"]
    assert 1 <= len(top) <= 5 and top[0]["params"] == report["winner"]["params"]
    for row in top:
        assert row["train_rmse"] >= 0 and row["holdout_rmse"] > 0 and row["cv_validation_rmse"] > 0
    test = report["metrics"]["test"]
    assert test["count"] == report["splits"]["test"] and np.isfinite(test["rmse_m"])
    assert {"rmse_x_m", "mae_y_m", "r2_z", "p95_m", "r2"} <= set(test)
    assert (run / "residuals_test.png").is_file() and (run / "residuals_train.png").is_file()
    assert list((run / "tensorboard").glob("events.out.tfevents.*"))
    assert not (run / "feature_bank").exists()

    saved = pq.read_table(run / "test_predictions.parquet")
    out = tmp_path / "predictions.parquet"
    assert main(["predict", "--model", str(run), "--data", str(sphere_set), "--out", str(out)]) == 0
    again = pq.read_table(out)
    assert again.column_names == list(PredictionWriter.COLUMNS)  # the CNNs' own schema
    assert set(again["split"].to_pylist()) == {"test"}

    def columns(table, names):
        return np.stack([table[name].to_numpy() for name in names], axis=1)

    predicted = ["x_pred", "y_pred", "z_pred"]
    np.testing.assert_array_equal(again["sample_id"].to_numpy(), saved["sample_id"].to_numpy())
    np.testing.assert_allclose(columns(again, predicted), columns(saved, predicted))
    rmse = euclidean_rmse(columns(again, predicted), columns(again, ["x_true", "y_true", "z_true"]))
    assert rmse == pytest.approx(test["rmse_m"], rel=1e-6)

    # The evaluation CLI reads the file as it reads a CNN's and finds the same RMSE.
    reports = tmp_path / "evaluation"
    args = ["--data", str(sphere_set), "--predictions", str(out), "--split", "test"]
    assert evaluate([*args, "--labels", "SVR", "--out", str(reports)]) == 0
    (evaluated,) = json.loads((reports / "report.json").read_text())["models"]
    assert evaluated["label"] == "SVR"
    assert evaluated["overall"]["rmse_m"] == pytest.approx(test["rmse_m"], rel=1e-6)
    assert evaluated["overall"]["count"] == test["count"]

    bundle = load_bundle(run)
    assert bundle["params"] == report["winner"]["params"]
    assert sorted(p.name for p in run.glob("model.*")) == ["model.json", "model.npz"]


def test_overfit_rule_removes_the_interpolating_winner_and_searches_again(sphere_set, tmp_path):
    # With far more HOG features than samples, least squares interpolates the train split
    # (train RMSE ~ 0), so it over-fits by any ratio; it still beats an SVR with C = 0.01,
    # which predicts little more than the mean, in cross-validation.
    run = tmp_path / "run"
    args = [
        "--colours",
        "gray",
        "--cells",
        "8",
        "--bins",
        "9",
        "--blocks",
        "2",
        "--pca",
        "none",
        "--C",
        "0.01",
        "--kernels",
        "rbf",
        "--families",
        "svr,linear",
        "--jobs",
        "1",
    ]
    assert main(["fit", "--data", str(sphere_set), "--out", str(run), *args]) == 0
    report = json.loads((run / "report.json").read_text())
    first, second = report["searches"]
    assert first["winner"].startswith("linear regression, no PCA") and first["overfits"]
    assert first["train_rmse"] * 10 <= first["holdout_rmse"]
    assert [r["name"] for r in report["removed_overfitters"]] == [first["winner"]]
    assert second["candidates"] == first["candidates"] - 1 and not second["overfits"]
    assert report["winner"]["params"]["model__family"] == "svr"


def _run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "stereo_lightning.svr", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )


def test_bad_input_is_one_line_and_exit_2(sphere_set, tmp_path):
    missing = _run_cli("fit", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "a"))
    assert missing.returncode == 2 and "no manifest shards" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1

    unknown = _run_cli(
        "fit", "--data", str(sphere_set), "--out", str(tmp_path / "b"), "--gamma", "1"
    )
    assert unknown.returncode == 2 and len(unknown.stderr.strip().splitlines()) == 1
    assert "--gamma" in unknown.stderr

    pca = _run_cli("fit", "--data", str(sphere_set), "--out", str(tmp_path / "c"), "--pca", "1.5")
    assert pca.returncode == 2 and "pca" in pca.stderr

    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "keep.txt").write_text("mine")
    taken = _run_cli("fit", "--data", str(sphere_set), "--out", str(existing))
    assert taken.returncode == 2 and "already exists" in taken.stderr
    assert (existing / "keep.txt").read_text() == "mine"

    # A pickle that would run code when loaded: refused by its name, never opened.
    marker = tmp_path / "payload-ran"
    bogus = tmp_path / "model.joblib"
    bogus.write_bytes(pickle_payload(marker))
    for model in (bogus, tmp_path):
        foreign = _run_cli(
            "predict", "--model", str(model), "--data", str(sphere_set),
            "--out", str(tmp_path / "p.parquet"),
        )  # fmt: skip
        assert foreign.returncode == 2 and len(foreign.stderr.strip().splitlines()) == 1
        assert (
            "no saved SVR model" in foreign.stderr or "pickles are never loaded" in foreign.stderr
        )
    assert not marker.exists() and not (tmp_path / "p.parquet").exists()


def test_a_manifest_without_holdout_split_is_refused(tmp_path):
    root = write_sphere_dataset(tmp_path / "cnn-like", count=20, splits=("train", "val", "test"))
    result = _run_cli("fit", "--data", str(root), "--out", str(tmp_path / "run"))
    assert result.returncode == 2 and "no holdout split" in result.stderr
    assert not (tmp_path / "run").exists()
