"""Uncertainty calibration and the attitude/uncertainty sections of the evaluation report."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.evaluation.calibration import (
    calibration_metrics,
    fit_temperature,
    flag,
    reliability,
    risk_coverage,
    temperature_text,
)
from stereo_lightning.evaluation.cli import main
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.testing import write_fake_dataset


def gaussian(n=40000, sigma=0.1, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, sigma, (n, 3)), np.full((n, 3), sigma)


def test_a_calibrated_gaussian_covers_68_and_95_percent_and_lies_on_the_diagonal():
    residual, sigma = gaussian()
    metrics = calibration_metrics(residual, sigma)
    assert metrics["coverage_1sigma"] == pytest.approx(0.683, abs=0.006)
    assert metrics["coverage_2sigma"] == pytest.approx(0.954, abs=0.004)
    curve = reliability(residual, sigma)
    np.testing.assert_allclose(curve["observed"], curve["nominal"], atol=0.01)


def test_the_temperature_undoes_an_overconfident_sigma_and_lowers_the_nll():
    residual, sigma = gaussian()
    overconfident = sigma / 3
    temperature = fit_temperature(residual, overconfident)
    assert temperature == pytest.approx(3.0, rel=0.01)
    before = calibration_metrics(residual, overconfident)
    after = calibration_metrics(residual, overconfident, temperature)
    assert before["coverage_1sigma"] < 0.3 and after["coverage_1sigma"] == pytest.approx(
        0.683, abs=0.01
    )
    assert after["nll"] < before["nll"]


def test_a_few_gross_errors_set_the_nll_temperature_and_not_the_coverage_one():
    """Heavy tails (the key-point model's: a wrong peak is metres off): the NLL temperature
    widens σ for the 3 % of gross errors and over-covers the rest; the coverage one puts 68 %
    inside 1σ and leaves the tails to 2σ."""
    residual, sigma = gaussian()
    residual[: len(residual) // 33] *= 30  # 3 % of the rows thirty times off
    nll_t = fit_temperature(residual, sigma, "nll")
    coverage_t = fit_temperature(residual, sigma, "coverage")
    assert nll_t > 4 and coverage_t == pytest.approx(1.0, rel=0.06)
    assert calibration_metrics(residual, sigma, nll_t)["coverage_1sigma"] > 0.95
    assert calibration_metrics(residual, sigma, coverage_t)["coverage_1sigma"] == pytest.approx(
        0.683, abs=0.002
    )
    with pytest.raises(ValueError, match="unknown temperature method"):
        fit_temperature(residual, sigma, "median")


def test_an_axis_whose_sigma_is_off_by_its_own_factor_gets_its_own_temperature():
    """Depth σ four times too small, lateral σ right: one factor puts 68 % of all errors inside
    1σ but leaves the depth tails outside 2σ; one per axis covers 68 / 95 % on every axis."""
    residual, sigma = gaussian()
    sigma = sigma.copy()
    sigma[:, 0] /= 4
    one = fit_temperature(residual, sigma, "coverage")
    per_axis = fit_temperature(residual, sigma, "coverage-per-axis")
    assert per_axis.shape == (3,)
    assert per_axis[0] == pytest.approx(4.0, rel=0.08)
    assert per_axis[1:] == pytest.approx([1.0, 1.0], rel=0.08)
    shared = calibration_metrics(residual, sigma, one)
    apart = calibration_metrics(residual, sigma, per_axis)
    assert shared["coverage_2sigma"] < 0.9 < 0.94 < apart["coverage_2sigma"]
    assert apart["coverage_1sigma"] == pytest.approx(0.683, abs=0.005)
    assert apart["temperature"] == pytest.approx(per_axis.tolist())  # kept as a list
    assert temperature_text(per_axis).count(" / ") == 2 and temperature_text(one).count("/") == 0


def test_risk_coverage_keeps_the_confident_samples_first_and_flag_uses_the_norm():
    residual = np.array([[0.1, 0, 0], [1.0, 0, 0], [0.2, 0, 0], [2.0, 0, 0]])
    sigma = np.array([[0.1] * 3, [1.0] * 3, [0.2] * 3, [2.0] * 3])
    curve = risk_coverage(residual, sigma, fractions=[0.5, 1.0])
    assert curve["rmse_m"][0] == pytest.approx(np.sqrt((0.01 + 0.04) / 2))
    assert curve["rmse_m"][1] == pytest.approx(np.sqrt((0.01 + 1 + 0.04 + 4) / 4))
    assert flag(sigma, threshold_m=1.0).tolist() == [False, True, False, True]


def test_the_report_has_attitude_against_zero_rotation_and_calibrated_sigma(tmp_path):
    data = write_fake_dataset(tmp_path / "d", name="pose-eval", attitude_noise_deg=5.0)
    rows = read_manifest(data).to_pylist()
    true = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    attitude = np.array([[r["roll"], r["pitch"], r["yaw"]] for r in rows])
    rng = np.random.default_rng(1)
    residual = rng.normal(0, 0.3, true.shape)
    extra = {f"{a}_pred": attitude[:, k] * 0.5 for k, a in enumerate(("roll", "pitch", "yaw"))}
    extra |= {f"{a}_true": attitude[:, k] for k, a in enumerate(("roll", "pitch", "yaw"))}
    extra |= {f"sigma_{a}_m": np.full(len(rows), 0.1) for a in "xyz"}  # 3× overconfident
    path = tmp_path / "pose.parquet"
    pq.write_table(predictions_table([r["sample_id"] for r in rows], true + residual, true,
                                     [r["split"] for r in rows], extra=extra), path)  # fmt: skip
    out = tmp_path / "report"
    assert main(["--data", str(data), "--out", str(out), "--split", "test",
                 "--predictions", str(path), "--labels", "pose",
                 "--sigma-threshold", "0.5"]) == 0  # fmt: skip
    model = json.loads((out / "report.json").read_text())["models"][0]
    assert model["attitude"]["rotation_rmse_deg"] < model["zero_rotation"]["rotation_rmse_deg"]
    raw_flags = model["calibration"]["raw"]["flags"]  # σ 0.1 m per axis: ‖σ‖ 0.17 m < 0.5
    assert raw_flags["flagged_fraction"] == 0 and raw_flags["threshold_m"] == 0.5
    calibrated = model["calibration"]["calibrated"]
    assert calibrated["temperature"] > 1.5  # fitted on the val rows
    assert calibrated["coverage_2sigma"] > model["calibration"]["raw"]["coverage_2sigma"]
    text = (out / "report.md").read_text()
    assert "## Attitude (degrees)" in text and "predicting zero rotation" in text
    assert "## Uncertainty" in text and "| pose | calibrated |" in text
    assert (out / "calibration_pose.png").stat().st_size > 10_000 and "calibration_pose.png" in text
    assert "least Gaussian NLL there" in text
    assert main(["--data", str(data), "--out", str(out), "--split", "test", "--overwrite",
                 "--predictions", str(path), "--labels", "pose",
                 "--calibration-method", "coverage"]) == 0  # fmt: skip
    assert "putting 68.3 % of its per-axis errors inside 1σ" in (out / "report.md").read_text()
    assert main(["--data", str(data), "--out", str(out), "--split", "test", "--overwrite",
                 "--predictions", str(path), "--labels", "pose",
                 "--calibration-method", "coverage-per-axis"]) == 0  # fmt: skip
    model = json.loads((out / "report.json").read_text())["models"][0]
    assert len(model["calibration"]["calibrated"]["temperature"]) == 3
    assert "T for x / y / z" in (out / "report.md").read_text()


def test_an_ensemble_averages_positions_and_rotations_and_its_sigma_is_the_spread(tmp_path):
    from stereo_lightning.evaluation.ensemble import main as ensemble_main

    ids, true = np.arange(4), np.zeros((4, 3))
    paths = []
    for k, offset in enumerate((-0.1, 0.0, 0.1)):
        extra = {"roll_pred": np.full(4, 2.0 * (k - 1)), "pitch_pred": np.zeros(4),
                 "yaw_pred": np.full(4, 10.0), "roll_true": np.zeros(4),
                 "pitch_true": np.zeros(4), "yaw_true": np.zeros(4)}  # fmt: skip
        path = tmp_path / f"m{k}.parquet"
        pq.write_table(predictions_table(ids, true + offset, true, "test", extra=extra), path)
        paths.append(path)
    out = tmp_path / "ensemble.parquet"
    assert ensemble_main(["--predictions", *map(str, paths), "--out", str(out)]) == 0
    table = pq.read_table(out).to_pydict()
    np.testing.assert_allclose(table["x_pred"], 0.0, atol=1e-12)
    np.testing.assert_allclose(table["sigma_x_m"], 0.1)  # std of -0.1, 0, 0.1 with ddof 1
    np.testing.assert_allclose(table["roll_pred"], 0.0, atol=1e-6)
    np.testing.assert_allclose(table["yaw_pred"], 10.0, atol=1e-6)
    # Members of other samples are refused in one line, and nothing is written.
    pq.write_table(predictions_table(ids + 10, true, true, "test"), tmp_path / "other.parquet")
    again = tmp_path / "again.parquet"
    assert ensemble_main(["--predictions", str(paths[0]), str(tmp_path / "other.parquet"),
                          "--out", str(again)]) == 2  # fmt: skip
    assert not again.exists()
    # An output that is one of its own inputs is refused, even with --overwrite.
    before = paths[0].read_bytes()
    args = ["--predictions", *map(str, paths), "--out", str(paths[0]), "--overwrite"]
    assert ensemble_main(args) == 2
    assert paths[0].read_bytes() == before
