"""`python -m stereo_lightning.svr fit|predict` end to end (svr.cli, svr.runs, svr.model_file)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.evaluation.cli import main as evaluate
from stereo_lightning.evaluation.metrics import euclidean_rmse
from stereo_lightning.svr.cli import main
from stereo_lightning.svr.runs import load_bundle
from stereo_lightning.tasks.callbacks import PredictionWriter
from tests.helpers import pickle_payload
from tests.svr.sphere_set import REPO, TINY, TINY_GRID, write_sphere_dataset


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
    (tmp_path / "no-model").mkdir()
    for model in (bogus, tmp_path / "no-model"):
        foreign = _run_cli(
            "predict", "--model", str(model), "--data", str(sphere_set),
            "--out", str(tmp_path / "predictions" / "p.parquet"),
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
