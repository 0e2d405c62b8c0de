"""make keypoint-curve: the key-point model's learning curve from finished make keypoints runs."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.pipelines.keypoint_curve import main
from stereo_lightning.pipelines.keypoint_runs import HYBRID_LABEL, KEYPOINT_LABEL
from stereo_lightning.testing import write_fake_dataset


def _size(reports, data, fraction: float, error_m: float) -> None:
    """One finished make keypoints run: its report.json and its two prediction files."""
    folder = reports / f"train{fraction:g}"
    folder.mkdir(parents=True)
    ids, true = np.arange(30), np.zeros((30, 3))
    offsets = np.random.default_rng(7).normal(0, error_m, (30, 3))
    models = {}
    for label, scale in ((KEYPOINT_LABEL, 1.0), (HYBRID_LABEL, 0.3)):
        path = folder / f"{label.replace(' ', '_')}.parquet"
        pq.write_table(predictions_table(ids, true + scale * offsets, true, "test"), path)
        models[label] = {"predictions": str(path)}
    result = {"fraction": fraction, "data": data.name, "data_root": str(data),
              "fit": {"best_epoch": 5}, "models": models}  # fmt: skip
    (folder / "report.json").write_text(json.dumps(result))


def test_the_curve_is_fitted_through_every_finished_size_and_refused_below_two(tmp_path, capsys):
    data = write_fake_dataset(tmp_path / "pairs", name="pairs", splits={"train": 40, "test": 4})
    reports = tmp_path / "reports"
    args = ["--reports", str(reports), "--cnn-predictions", str(tmp_path / "no-gap")]
    _size(reports, data, 0.25, 1.0)
    assert main(args) == 2
    assert "1 finished training size(s); a curve needs two" in capsys.readouterr().err
    _size(reports, data, 1.0, 0.5)  # four times the pairs, half the error: n^-0.5
    assert main(args) == 0
    curves = json.loads((reports / "curve.json").read_text())
    assert [row["pairs"] for row in curves["keypoint"]["rows"]] == [10, 40]
    assert curves["keypoint"]["exponent"] == pytest.approx(-0.5)
    low, high = curves["keypoint"]["interval"]["exponent"]
    assert low - 1e-9 <= -0.5 <= high + 1e-9  # every resample: the same exact halving
    text = (reports / "curve.md").read_text()
    assert f"| {KEYPOINT_LABEL} | 40 |" in text and "n^-0.50" in text
    assert (reports / "learning_curve.png").stat().st_size > 10_000
