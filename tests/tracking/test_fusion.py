"""Two estimators' answers averaged per axis, the weights fitted on validation."""

import json

import numpy as np
import pytest

from stereo_lightning.evaluation.predictions import SIGMA_COLUMNS, predictions_table
from stereo_lightning.tracking.fusion import axis_weights, main


def test_the_weights_are_inverse_variance_for_independent_errors_and_clipped():
    rng = np.random.default_rng(0)
    first = rng.normal(0, [1.0, 2.0, 1.0], size=(20000, 3))
    second = rng.normal(0, [2.0, 1.0, 1.0], size=(20000, 3))
    np.testing.assert_allclose(axis_weights(first, second), [0.2, 0.8, 0.5], atol=0.02)
    assert axis_weights(first, first).tolist() == [0.0, 0.0, 0.0]  # the same answer: keep the first
    worse_alike = first * 3.0  # a second that only magnifies the first's error
    np.testing.assert_array_equal(axis_weights(first, worse_alike), [0.0, 0.0, 0.0])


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
    weights = json.loads(out.with_suffix(".weights.json").read_text())["second_weight"]
    assert weights[0] < 0.5 < weights[1]  # depth from the first, the rest from the second
    assert np.all(np.array(fused["sigma_x_m"]) < 0.03)
    assert "weight of the second per axis" in capsys.readouterr().out
    assert main(args) == 2  # never over what was written
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main([*args[:4], "--out", args[1], "--overwrite"]) == 2  # nor over an input
    assert "is the --first file" in capsys.readouterr().err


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
