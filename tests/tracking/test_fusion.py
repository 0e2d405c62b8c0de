"""Two estimators' answers averaged per axis, by their calibrated variances or by one weight
per axis, what each needs fitted on validation."""

import json

import numpy as np
import pytest

from stereo_lightning.evaluation.predictions import SIGMA_COLUMNS, predictions_table
from stereo_lightning.tracking.fusion import axis_weights, fit_fusion, fuse, inverse_variance, main


def test_the_weights_are_inverse_variance_for_independent_errors_and_clipped():
    rng = np.random.default_rng(0)
    first = rng.normal(0, [1.0, 2.0, 1.0], size=(20000, 3))
    second = rng.normal(0, [2.0, 1.0, 1.0], size=(20000, 3))
    np.testing.assert_allclose(axis_weights(first, second), [0.2, 0.8, 0.5], atol=0.02)
    assert axis_weights(first, first).tolist() == [0.0, 0.0, 0.0]  # the same answer: keep the first
    worse_alike = first * 3.0  # a second that only magnifies the first's error
    np.testing.assert_array_equal(axis_weights(first, worse_alike), [0.0, 0.0, 0.0])


def test_inverse_variance_lets_the_one_that_knows_it_is_lost_drop_out():
    first, second = np.array([16.0, 1.0, 0.5]), np.array([16.3, 1.1, 0.5])
    position, sigma = inverse_variance(first, second, [0.1, 0.1, 0.1], [0.1, 0.1, 100.0])
    assert position[:2] == pytest.approx([16.15, 1.05]) and position[2] == pytest.approx(0.5)
    assert sigma[:2] == pytest.approx([0.1 / np.sqrt(2)] * 2) and sigma[2] == pytest.approx(
        0.1, rel=1e-5
    )
    lost, sigma = inverse_variance(first, second, [np.nan, 0.1, 0.1], [0.2, np.inf, 0.0])
    assert lost.tolist() == [16.3, 1.0, 0.5] and sigma[:2].tolist() == [0.2, 0.1]
    assert np.isnan(inverse_variance(first, second, [np.nan] * 3, [0.0] * 3)[1]).all()


def test_per_frame_weights_beat_one_weight_where_the_second_is_sometimes_broken():
    """The second estimator fails on a fifth of the frames and says so in its σ: one weight
    per axis has to trust it everywhere or nowhere; the calibrated variances drop it there."""
    rng = np.random.default_rng(2)
    n = 20000
    first_error = rng.normal(0, 0.04, (n, 3))
    broken = rng.random(n) < 0.2
    second_sigma = np.where(broken[:, None], 1.0, 0.02) * np.ones((n, 3))
    second_error = rng.normal(0, 1, (n, 3)) * second_sigma
    first_sigma = np.full((n, 3), 0.02)  # reported at half its spread: the temperature mends it
    fitted = fit_fusion(first_error, first_sigma, second_error, second_sigma, "inverse-variance")
    assert fitted["temperatures"][0] == pytest.approx([2.0] * 3, rel=0.05)
    by_sigma, _ = fuse(fitted, first_error, second_error, first_sigma, second_sigma)
    one_weight, _ = fuse(fit_fusion(first_error, None, second_error, None, "axis"),
                         first_error, second_error)  # fmt: skip

    def rmse(error):
        return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))

    assert rmse(by_sigma) < 0.75 * min(rmse(one_weight), rmse(first_error))


def write(path, ids, predicted, true, sigma, splits):
    import pyarrow.parquet as pq

    extra = {name: sigma[:, k] for k, name in enumerate(SIGMA_COLUMNS)}
    pq.write_table(predictions_table(ids, predicted, true, splits, extra=extra), path)


def test_the_fused_file_is_sharper_than_either_on_the_rows_it_was_not_fitted_on(tmp_path, capsys):
    import pyarrow.parquet as pq

    rng = np.random.default_rng(1)
    n = 400
    ids = np.arange(n)
    true = rng.uniform(12, 20, size=(n, 3))
    splits = ["val"] * (n // 2) + ["test"] * (n // 2)
    first = true + rng.normal(0, [0.04, 0.02, 0.02], size=(n, 3))
    second = true + rng.normal(0, [0.06, 0.01, 0.01], size=(n, 3))
    write(tmp_path / "a.parquet", ids, first, true, np.full((n, 3), 0.03), splits)
    order = ids[::-1]  # the second file's rows in another order: matched by sample id
    write(tmp_path / "b.parquet", order, second[order], true[order], np.full((n, 3), 0.02),
          [splits[i] for i in order])  # fmt: skip
    out = tmp_path / "fused.parquet"
    args = ["--first", str(tmp_path / "a.parquet"), "--second", str(tmp_path / "b.parquet"),
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    fused = pq.read_table(out).to_pydict()
    test = np.array(fused["split"]) == "test"
    predicted = np.stack([np.array(fused[f"{a}_pred"]) for a in "xyz"], axis=1)

    def rmse(values):
        return float(np.sqrt(np.mean(np.sum((values[test] - true[test]) ** 2, axis=1))))

    assert rmse(predicted) < 0.9 * min(rmse(first), rmse(second))
    fitted = json.loads(out.with_suffix(".weights.json").read_text())
    assert fitted["method"] == "inverse-variance" and fitted["fit_split"] == "val"
    first_temperature, second_temperature = fitted["temperatures"]  # σ 0.03 and 0.02 reported
    assert first_temperature[0] > 1 > first_temperature[1] and second_temperature[0] > 2
    assert np.all(np.array(fused["sigma_x_m"]) < 0.04)
    assert "inverse of each calibrated variance" in capsys.readouterr().out
    axis = tmp_path / "axis.parquet"
    assert main([*args[:4], "--out", str(axis), "--method", "axis"]) == 0
    weights = json.loads(axis.with_suffix(".weights.json").read_text())["second_weight"]
    assert weights[0] < 0.5 < weights[1]  # depth from the first, the rest from the second
    assert "with one weight of the second per axis" in capsys.readouterr().out
    assert main(args) == 2  # never over what was written
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main([*args[:4], "--out", args[1], "--overwrite"]) == 2  # nor over an input
    assert "is the --first file" in capsys.readouterr().err


def test_a_fit_is_applied_to_another_pair_of_files_as_it_is(tmp_path, capsys):
    """A shifted test set has no validation rows of its own: the clean set's fit is applied."""
    import pyarrow.parquet as pq

    rng = np.random.default_rng(3)
    n = 200
    ids, true = np.arange(n), rng.uniform(12, 20, size=(n, 3))
    splits = ["val"] * (n // 2) + ["test"] * (n // 2)
    first, second = (true + rng.normal(0, 0.03, (n, 3)) for _ in range(2))
    sigma = rng.uniform(0.01, 0.05, (n, 3))
    for name, values in (("a", first), ("b", second)):
        write(tmp_path / f"{name}.parquet", ids, values, true, sigma, splits)
    clean = tmp_path / "clean.parquet"
    assert main(["--first", str(tmp_path / "a.parquet"), "--second", str(tmp_path / "b.parquet"),
                 "--out", str(clean)]) == 0  # fmt: skip
    test = slice(n // 2, n)
    for name, values in (("ta", first), ("tb", second)):
        write(tmp_path / f"{name}.parquet", ids[test], values[test], true[test], sigma[test],
              splits[test])  # fmt: skip
    shifted = tmp_path / "shifted.parquet"
    args = ["--first", str(tmp_path / "ta.parquet"), "--second", str(tmp_path / "tb.parquet"),
            "--out", str(shifted), "--fitted", str(clean.with_suffix(".weights.json"))]  # fmt: skip
    assert main(args) == 0
    both = [pq.read_table(p).to_pydict() for p in (clean, shifted)]
    assert both[1]["x_pred"] == pytest.approx(both[0]["x_pred"][n // 2 :])
    written = json.loads(shifted.with_suffix(".weights.json").read_text())
    assert written["fitted"].endswith("clean.weights.json") and "fit_split" not in written
    capsys.readouterr()
    (tmp_path / "bad.json").write_text('{"method": "axis"}')
    assert main([*args[:-1], str(tmp_path / "bad.json"), "--overwrite"]) == 2
    assert "not a fusion's weights" in capsys.readouterr().err


@pytest.mark.parametrize("mismatch", ["missing frames", "another set's truth"])
def test_files_of_different_frames_are_refused_in_one_line(tmp_path, capsys, mismatch):
    ids, true = np.arange(4), np.tile([16.0, 0.0, 0.0], (4, 1))
    sigma, splits = np.full((4, 3), 0.1), ["val", "val", "test", "test"]
    write(tmp_path / "a.parquet", ids, true, true, sigma, splits)
    if mismatch == "missing frames":
        write(tmp_path / "b.parquet", ids[:3], true[:3], true[:3], sigma[:3], splits[:3])
        expected = "lacks 1 of the frames"
    else:
        write(tmp_path / "b.parquet", ids, true, true + 1.0, sigma, splits)
        expected = "disagree on the truth"
    args = ["--first", str(tmp_path / "a.parquet"), "--second", str(tmp_path / "b.parquet"),
            "--out", str(tmp_path / "fused.parquet")]  # fmt: skip
    assert main(args) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "fused.parquet").exists()
