"""The evaluation: hand-computed numbers from known predictions, and the CLI's report."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.evaluation.cli import main
from stereo_lightning.evaluation.metrics import (
    band_metrics,
    disparity_error_px,
    euclidean_rmse,
    position_metrics,
)
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.testing import write_fake_dataset

# Four samples whose errors are 3-4-5 and 6-8-10 triangles: distances 0.5, 1, 2, 0 m.
TRUE = np.array([[12.0, 0.0, 0.0], [16.0, 1.0, -1.0], [20.0, 2.0, 0.0], [50.0, -2.0, 1.0]])
ERROR = np.array([[0.3, 0.4, 0.0], [0.0, 0.0, 1.0], [1.2, 0.0, 1.6], [0.0, 0.0, 0.0]])
PREDICTED = TRUE + ERROR
FOCAL_PX, BASELINE_M = 160.0, 2.0  # 320 px wide, 90° HFOV: f·B = 320 px·m


def test_an_error_of_3_4_0_scores_rmse_5_and_3_4_0_per_axis():
    true = np.array([[12.0, 0.0, 0.0], [20.0, 1.0, -1.0], [30.0, -1.0, 2.0]])
    predicted = true + np.array([3.0, 4.0, 0.0])
    m = position_metrics(predicted, true)
    assert euclidean_rmse(predicted, true) == pytest.approx(5.0)
    assert euclidean_rmse(true, predicted) == pytest.approx(5.0)  # symmetric: a sklearn scorer
    assert (m["count"], m["rmse_m"], m["mean_distance_m"], m["p95_m"], m["max_m"]) == (
        3,
        pytest.approx(5.0),
        pytest.approx(5.0),
        pytest.approx(5.0),
        pytest.approx(5.0),
    )
    assert [m[f"rmse_{a}_m"] for a in "xyz"] == pytest.approx([3.0, 4.0, 0.0])
    assert [m[f"mae_{a}_m"] for a in "xyz"] == pytest.approx([3.0, 4.0, 0.0])
    assert [m[f"bias_{a}_m"] for a in "xyz"] == pytest.approx([3.0, 4.0, 0.0])
    assert m["mae_m"] == pytest.approx(7.0 / 3)
    # A constant offset: SS_res 3·3² = 27 over x's SS_tot (26² + 2² + 28²)/9 about its mean
    # 62/3; 3·4² = 48 over y's SS_tot 2; z perfect.
    r2_x, r2_y = 1 - 27 / (1464 / 9), 1 - 48 / 2
    assert [m["r2_x"], m["r2_y"], m["r2_z"]] == pytest.approx([r2_x, r2_y, 1.0])
    assert m["r2"] == pytest.approx((r2_x + r2_y + 1.0) / 3)


def test_the_squared_distances_are_averaged_before_the_root():
    # distances 5 and 0: sqrt((25 + 0) / 2), not the mean distance 2.5 nor 5/sqrt(6).
    predicted = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    true = np.zeros((2, 3))
    assert position_metrics(predicted, true)["rmse_m"] == pytest.approx(np.sqrt(12.5))
    assert position_metrics(predicted, true)["mean_distance_m"] == pytest.approx(2.5)


def test_r2_of_a_constant_true_axis_is_undefined_and_left_out_of_the_mean():
    true = np.array([[12.0, 0.0, 1.0], [20.0, 1.0, 1.0], [30.0, 2.0, 1.0]])
    m = position_metrics(true + np.array([0.0, 0.0, 0.5]), true)
    assert np.isnan(m["r2_z"]) and m["r2_x"] == 1 and m["r2"] == 1


def test_overall_metrics_match_the_hand_computed_values():
    m = position_metrics(PREDICTED, TRUE)
    assert m["count"] == 4
    assert m["rmse_m"] == pytest.approx(np.sqrt((0.25 + 1 + 4 + 0) / 4))
    assert m["mean_distance_m"] == pytest.approx((0.5 + 1 + 2 + 0) / 4)
    assert m["mae_m"] == pytest.approx((0.3 + 0.4 + 1 + 1.2 + 1.6) / 12)
    # sorted distances 0, 0.5, 1, 2; the 95th percentile sits at rank 0.95·3 = 2.85.
    assert m["p95_m"] == pytest.approx(1 + 0.85 * (2 - 1))
    assert m["max_m"] == pytest.approx(2.0)
    assert m["rmse_x_m"] == pytest.approx(np.sqrt((0.09 + 1.44) / 4))
    assert m["rmse_y_m"] == pytest.approx(np.sqrt(0.16 / 4))
    assert m["rmse_z_m"] == pytest.approx(np.sqrt((1 + 2.56) / 4))
    assert m["mae_z_m"] == pytest.approx((1 + 1.6) / 4)
    assert m["bias_x_m"] == pytest.approx((0.3 + 1.2) / 4)
    # x: mean 24.5, SS_tot = 12.5² + 8.5² + 4.5² + 25.5²
    r2_x = 1 - 1.53 / (12.5**2 + 8.5**2 + 4.5**2 + 25.5**2)
    r2_y = 1 - 0.16 / (0.25**2 + 0.75**2 + 1.75**2 + 2.25**2)
    r2_z = 1 - 3.56 / 2.0  # z: 0, −1, 0, 1 has mean 0 and SS_tot 2
    assert m["r2_x"] == pytest.approx(r2_x)
    assert m["r2_y"] == pytest.approx(r2_y)
    assert m["r2_z"] == pytest.approx(r2_z)
    assert m["r2"] == pytest.approx((r2_x + r2_y + r2_z) / 3)
    assert m["rmse_m"] ** 2 == pytest.approx(
        m["rmse_x_m"] ** 2 + m["rmse_y_m"] ** 2 + m["rmse_z_m"] ** 2
    )


def test_r2_agrees_with_scikit_learn():
    from sklearn.metrics import r2_score

    rng = np.random.default_rng(0)
    true = rng.normal(size=(50, 3)) * [3, 2, 1] + [16, 0, 0]
    predicted = true + rng.normal(scale=0.3, size=true.shape)
    assert position_metrics(predicted, true)["r2"] == pytest.approx(r2_score(true, predicted))


def test_the_per_coordinate_readings_agree_with_keras_and_scikit_learn():
    from sklearn.metrics import mean_squared_error, root_mean_squared_error

    rng = np.random.default_rng(3)
    true = rng.normal(size=(50, 3)) * [5.0, 9.0, 3.0]
    predicted = true + rng.normal(size=(50, 3)) * [0.1, 1.0, 0.3]
    m = position_metrics(predicted, true)
    # Keras's RootMeanSquaredError and sqrt(mean_squared_error): one mean over samples and axes.
    assert m["rmse_pooled_m"] == pytest.approx(np.sqrt(mean_squared_error(true, predicted)))
    assert m["rmse_pooled_m"] == pytest.approx(m["rmse_m"] / np.sqrt(3))
    # scikit-learn's RMSE scorer: the per-axis RMSEs, averaged.
    assert m["rmse_axis_mean_m"] == pytest.approx(root_mean_squared_error(true, predicted))
    assert m["rmse_pooled_m"] > m["rmse_axis_mean_m"]  # one axis dominates the error


def test_perfect_predictions_score_zero_error_and_r2_one():
    m = position_metrics(TRUE, TRUE)
    assert m["rmse_m"] == 0 and m["p95_m"] == 0 and m["r2"] == 1


def test_bad_arrays_are_refused():
    with pytest.raises(ValueError, match="shape"):
        position_metrics(PREDICTED[:, :2], TRUE[:, :2])
    with pytest.raises(ValueError, match="NaN"):
        position_metrics(np.full((4, 3), np.nan), TRUE)
    with pytest.raises(ValueError, match="increasing"):
        band_metrics(PREDICTED, TRUE, edges=(20, 12))


def test_disparity_conversion_is_f_b_dz_over_z_squared():
    # docs/thesis.md §1: at 320 px, a pixel of disparity is 45 cm of depth at 12 m, 1.25 m at 20 m.
    assert disparity_error_px(0.45, 12.0, FOCAL_PX, BASELINE_M) == pytest.approx(1.0)
    assert disparity_error_px(1.25, 20.0, FOCAL_PX, BASELINE_M) == pytest.approx(1.0)
    assert disparity_error_px(0.3, 12.0, FOCAL_PX, BASELINE_M) == pytest.approx(320 * 0.3 / 144)
    # The same as differencing the exact disparities, to first order.
    rig = StereoRig(320, 180, 90.0, 2.0)
    assert rig.focal_px == pytest.approx(FOCAL_PX)
    exact = rig.disparity(30.0) - rig.disparity(30.01)
    assert disparity_error_px(0.01, 30.0, rig.focal_px, 2.0) == pytest.approx(exact, rel=1e-3)


def test_band_breakdown_matches_the_hand_computed_values():
    rows = band_metrics(PREDICTED, TRUE, (12, 20, 30, 50), FOCAL_PX, BASELINE_M)
    assert [r["band"] for r in rows] == ["12–20 m", "20–30 m", "30–50 m"]
    # Half-open bands: 20 m falls in 20–30, and the last band keeps its top edge (50 m).
    assert [r["count"] for r in rows] == [2, 1, 1]
    near, middle, far = rows
    assert near["rmse_m"] == pytest.approx(np.sqrt((0.25 + 1) / 2))
    assert middle["rmse_m"] == pytest.approx(2.0)
    assert far["rmse_m"] == pytest.approx(0.0)
    # Depth errors in disparity pixels: 0.3 m at 12 m and 0 at 16 m; 1.2 m at 20 m.
    assert near["disparity_rmse_px"] == pytest.approx(np.sqrt(((320 * 0.3 / 144) ** 2) / 2))
    assert near["disparity_mae_px"] == pytest.approx(320 * 0.3 / 144 / 2)
    assert middle["disparity_rmse_px"] == pytest.approx(320 * 1.2 / 400)
    assert near["pixel_m_at_low"] == pytest.approx(0.45)
    assert near["pixel_m_at_high"] == pytest.approx(1.25)
    assert far["pixel_m_at_high"] == pytest.approx(7.8125)


def test_an_empty_band_is_reported_with_count_zero():
    rows = band_metrics(PREDICTED[:2], TRUE[:2], (12, 20, 30))
    assert rows[1]["count"] == 0 and "rmse_m" not in rows[1]


# -- the command line ----------------------------------------------------------------------


@pytest.fixture
def dataset(tmp_path):
    return write_fake_dataset(tmp_path / "data", name="fake-eval", size=(64, 36))


def _write_predictions(root, path, offset, latency=None):
    table = read_manifest(root, columns=["sample_id", "x", "y", "z", "split"])
    test = table.filter(table.column("split").to_numpy(zero_copy_only=False) == "test")
    true = np.stack([test.column(a).to_numpy() for a in "xyz"], axis=1)
    ids = test.column("sample_id").to_numpy()
    latencies = None if latency is None else np.full(len(ids), latency)
    pq.write_table(predictions_table(ids, true + offset, true, "test", latencies), path)
    return true


def test_cli_writes_the_report_with_the_known_numbers(dataset, tmp_path):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    true = _write_predictions(dataset, a, [0.03, 0.04, 0.0])
    _write_predictions(dataset, b, [0.0, 0.0, -0.1], latency=12.5)
    out = tmp_path / "report"
    args = ["--data", str(dataset), "--out", str(out), "--predictions", str(a), str(b)]
    assert main([*args, "--labels", "net", "classical"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["dataset"] == "fake-eval"
    net, classical = report["models"]
    assert net["label"] == "net" and net["overall"]["count"] == len(true)
    assert net["overall"]["rmse_m"] == pytest.approx(0.05)
    assert net["overall"]["rmse_y_m"] == pytest.approx(0.04)
    assert classical["overall"]["p95_m"] == pytest.approx(0.1)
    assert classical["latency"]["median_ms"] == pytest.approx(12.5)
    assert net["latency"] is None
    # The rig of the card (64 px, 90°: f = 32 px) converts the 3 cm depth error to pixels.
    near = net["bands"][0]
    in_near = true[(true[:, 0] >= 12) & (true[:, 0] < 20), 0]
    expected = np.sqrt(np.mean((32 * 2 * 0.03 / in_near**2) ** 2))
    assert near["disparity_rmse_px"] == pytest.approx(expected)
    text = (out / "report.md").read_text()
    assert "| net |" in text and "| classical |" in text and "5.00" in text
    # Bands no test sample falls in stay in the JSON with count 0, not in the table.
    for band in net["bands"]:
        assert (f"| net | {band['band']} |" in text) == (band["count"] > 0)
    for label in ("net", "classical"):
        assert (out / f"residuals_{label}.png").stat().st_size > 1000


def test_cli_keeps_an_existing_report_unless_told_to_overwrite(dataset, tmp_path, capsys):
    a = tmp_path / "a.parquet"
    _write_predictions(dataset, a, [0.03, 0.04, 0.0])
    out = tmp_path / "report"
    args = ["--data", str(dataset), "--out", str(out), "--predictions", str(a)]
    assert main(args) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    _write_predictions(dataset, a, [0.3, 0.0, 0.0])
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "report.md exists; pass --overwrite" in err and "\n" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main([*args, "--overwrite"]) == 0
    assert json.loads((out / "report.json").read_text())["models"][0]["overall"]["rmse_m"] > 0.2


def test_cli_scores_only_the_requested_split(dataset, tmp_path):
    table = read_manifest(dataset, columns=["sample_id", "x", "y", "z", "split"])
    true = np.stack([table.column(a).to_numpy() for a in "xyz"], axis=1)
    in_val = table.column("split").to_numpy(zero_copy_only=False) == "val"
    predicted = true + np.where(in_val[:, None], [0.0, 0.0, 0.2], [0.0, 0.0, 5.0])
    every = tmp_path / "every.parquet"
    pq.write_table(predictions_table(table.column("sample_id").to_numpy(), predicted, true), every)
    out = tmp_path / "report"
    args = ["--data", str(dataset), "--out", str(out), "--predictions", str(every)]
    assert main([*args, "--split", "val"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["models"][0]["overall"]["count"] == in_val.sum()
    assert report["models"][0]["overall"]["rmse_m"] == pytest.approx(0.2)


def test_cli_refuses_predictions_of_another_dataset_and_writes_nothing(dataset, tmp_path, capsys):
    bad = tmp_path / "bad.parquet"
    table = predictions_table([0, 1], np.ones((2, 3)) * 15, np.ones((2, 3)) * 15)
    pq.write_table(table, bad)
    out = tmp_path / "report"
    assert main(["--data", str(dataset), "--out", str(out), "--predictions", str(bad)]) == 2
    assert "another dataset" in capsys.readouterr().err
    assert not out.exists()


def test_cli_refuses_a_file_without_the_prediction_columns(dataset, tmp_path, capsys):
    bad = tmp_path / "bad.parquet"
    pq.write_table(read_manifest(dataset), bad)
    out = tmp_path / "report"
    assert main(["--data", str(dataset), "--out", str(out), "--predictions", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "x_pred" in err and err.count("\n") == 1
    assert not out.exists()


def test_cli_points_a_checkpoint_to_predict(dataset, tmp_path, capsys):
    ckpt = tmp_path / "best.ckpt"
    ckpt.write_bytes(b"weights")
    args = ["--data", str(dataset), "--out", str(tmp_path / "r"), "--predictions", str(ckpt)]
    assert main(args) == 2
    assert "predict" in capsys.readouterr().err


def test_cli_refuses_mismatched_labels(dataset, tmp_path, capsys):
    a = tmp_path / "a.parquet"
    _write_predictions(dataset, a, [0, 0, 0])
    out = tmp_path / "report"
    args = ["--data", str(dataset), "--out", str(out), "--predictions", str(a)]
    assert main([*args, "--labels", "x", "y"]) == 2
    assert "--labels" in capsys.readouterr().err


def test_the_training_clis_prediction_files_have_the_columns_the_evaluation_reads():
    from stereo_lightning.evaluation.predictions import REQUIRED_COLUMNS
    from stereo_lightning.tasks.callbacks import PredictionWriter

    assert set(REQUIRED_COLUMNS) <= set(PredictionWriter.COLUMNS)


def test_a_models_own_columns_and_splits_come_back_in_sample_order(tmp_path):
    from stereo_lightning.dataset import DatasetError
    from stereo_lightning.evaluation.predictions import flag_columns, read_predictions

    ids = np.array([5, 2, 9])
    table = predictions_table(ids, np.zeros((3, 3)), np.zeros((3, 3)), ["test", "val", "test"],
                              extra={"low_confidence": np.array([True, False, False])})  # fmt: skip
    path = tmp_path / "p.parquet"
    pq.write_table(table, path)
    found = read_predictions(path, "p")
    assert found.sample_ids.tolist() == [2, 5, 9] and found.split.tolist() == [
        "val",
        "test",
        "test",
    ]
    assert flag_columns(path, ("low_confidence",))["low_confidence"].tolist() == [
        False,
        True,
        False,
    ]
    with pytest.raises(DatasetError, match="lacks column"):
        flag_columns(path, ("failed",))


def test_a_replaced_report_keeps_no_figure_of_a_model_it_no_longer_holds(dataset, tmp_path):
    a = tmp_path / "a.parquet"
    _write_predictions(dataset, a, [0.03, 0.04, 0.0])
    out = tmp_path / "report"
    args = ["--data", str(dataset), "--out", str(out), "--predictions", str(a)]
    assert main([*args, "--labels", "old name"]) == 0
    assert main([*args, "--labels", "new name", "--overwrite"]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["residuals_new_name.png"]


def test_errors_and_flags_of_one_split_leave_the_others_out(tmp_path):
    """A prediction file may hold the validation split beside the test split (σ's
    temperature is fitted there): a test figure reads the test rows only."""
    from stereo_lightning.evaluation.predictions import (
        error_distances,
        flag_columns,
        predictions_table,
    )

    true = np.zeros((4, 3))
    predicted = np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0], [4.0, 0, 0]])
    flags = {"low_confidence": np.array([True, False, True, True])}
    table = predictions_table([3, 0, 2, 1], predicted, true, ["val", "test", "val", "test"],
                              extra=flags)  # fmt: skip
    path = tmp_path / "p.parquet"
    pq.write_table(table, path)
    np.testing.assert_allclose(error_distances(path), [2.0, 4.0, 3.0, 1.0])  # by sample id
    np.testing.assert_allclose(error_distances(path, "test"), [2.0, 4.0])
    assert flag_columns(path, ("low_confidence",), "test")["low_confidence"].tolist() == [
        False,
        True,
    ]


def test_cli_refuses_a_file_missing_some_of_a_splits_samples(dataset, tmp_path, capsys):
    whole = tmp_path / "whole.parquet"
    _write_predictions(dataset, whole, [0.0, 0.0, 0.0])
    table = pq.read_table(whole)
    short = tmp_path / "short.parquet"
    pq.write_table(table.slice(1), short)  # the first test sample left out
    out = tmp_path / "report"
    for split in (["--split", "test"], []):  # asked for, or the split the file names
        capsys.readouterr()
        assert main(["--data", str(dataset), "--out", str(out), "--predictions", str(short),
                     *split]) == 2  # fmt: skip
        err = capsys.readouterr().err.strip()
        assert (
            f"1 of the {table.num_rows} sequences (pairs) of split 'test' have no prediction" in err
        )
        assert "\n" not in err and not out.exists()


@pytest.mark.parametrize("value", [1e300, np.inf, np.nan])
def test_cli_refuses_values_no_model_gives(dataset, tmp_path, capsys, value):
    a = tmp_path / "a.parquet"
    _write_predictions(dataset, a, [0.0, 0.0, 0.0])
    table = pq.read_table(a)
    x = table["x_pred"].to_numpy().copy()
    x[0] = value
    pq.write_table(table.set_column(table.schema.get_field_index("x_pred"), "x_pred",
                                    pa.array(x)), a)  # fmt: skip
    out = tmp_path / "report"
    capsys.readouterr()
    assert main(["--data", str(dataset), "--out", str(out), "--predictions", str(a)]) == 2
    err = capsys.readouterr().err.strip()
    assert ("beyond ±1e+06" if np.isfinite(value) else "NaN or infinite") in err
    assert "\n" not in err and not out.exists()
