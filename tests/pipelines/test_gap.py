"""make gap's report: intervals beside every figure, and one ratio per factor."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.pipelines.gap import VARIANTS, main, summary, write_report


def _variant(tmp_path, key: str, data: str, error_m: float) -> dict:
    ids = np.arange(40)
    # Each rig's plan draws its own poses; one plan rendered twice (the 640 pipeline) has one.
    true = np.random.default_rng(len(data)).normal(15.0, 2.0, (40, 3))
    rows = {}
    for model, scale in (("cnn", error_m), ("classical", 0.1)):
        offsets = np.random.default_rng(len(key)).normal(0, scale, (40, 3))
        path = tmp_path / f"{key}-{model}.parquet"
        pq.write_table(predictions_table(ids, true + offsets, true, "test"), path)
        distance = np.linalg.norm(offsets, axis=1)
        entry = {"overall": {"count": 40, "rmse_m": float(np.sqrt(np.mean(distance**2))),
                             "median_m": float(np.median(distance)), "p95_m": 1.0,
                             "rmse_x_m": 0.1, "rmse_y_m": 0.1, "rmse_z_m": 0.1}}  # fmt: skip
        rows[model] = summary(entry, path)
    label = next(v.label for v in VARIANTS if v.key == key)
    return {"variant": key, "label": label, "data": data, "fit": {"best_epoch": 7}, **rows}


def test_the_report_orders_the_chain_and_gives_each_factor_its_interval(tmp_path):
    results = [  # in run order; the report puts them in the chain's order
        _variant(tmp_path, "fitted-rig-mirror", "fitted", 0.4),
        _variant(tmp_path, "old-rig-thesis", "old", 1.0),
        _variant(tmp_path, "old-rig-mirror", "old", 0.8),
    ]
    text = write_report(tmp_path / "report", results, 0.25).read_text()
    saved = json.loads((tmp_path / "report" / "report.json").read_text())
    ratios = saved["factors"]["cnn"]
    assert [r["to"] for r in ratios] == [results[2]["label"], results[0]["label"]]
    assert ratios[0]["paired"] and not ratios[1]["paired"]  # same dataset, then another rig
    for r in ratios:
        assert r["interval"][0] <= r["ratio"] <= r["interval"][1]
    product = ratios[0]["ratio"] * ratios[1]["ratio"]
    cnn = {r["variant"]: r["cnn"]["rmse_m"] for r in results}
    assert product == pytest.approx(cnn["fitted-rig-mirror"] / cnn["old-rig-thesis"])
    low, high = results[0]["cnn"]["rmse_interval_m"]
    assert low <= results[0]["cnn"]["rmse_m"] <= high
    assert "## One factor at a time" in text and "[" in text
    from stereo_lightning.pipelines.gap import benchmark_records

    names = {r["name"]: r for r in benchmark_records(results, 0.25)}
    low = names["gap_fitted_rig_mirror_cnn_test_rmse_low_m"]["value"]
    assert low <= names["gap_fitted_rig_mirror_cnn_test_rmse_m"]["value"]
    assert names["gap_old_rig_thesis_classical_test_median_m"]["command"] == "make gap"
    # Another training size writes its own report beside the 813-pair one, never over it.
    before = (tmp_path / "report" / "report.md").read_text()
    whole = write_report(tmp_path / "report", results, 1.0)
    assert (
        whole.name == "report-train1.md"
        and (tmp_path / "report" / "report.md").read_text() == before
    )


def test_unknown_variants_and_fractions_are_refused(capsys):
    for args in (["--variants", "nope"], ["--train-fraction", "0"]):
        with pytest.raises(SystemExit) as stop:
            main(args)
        assert stop.value.code == 2
    assert "unknown variants" in capsys.readouterr().err


def test_one_plan_rendered_two_ways_is_compared_paired(tmp_path):
    """The 640×360 pipeline renders the fitted rig's own plan: the same test poses in another
    dataset, so its factor is paired; another rig's plan is not."""
    from stereo_lightning.pipelines.gap import same_test_poses

    ids, true = np.arange(30), np.random.default_rng(0).normal(15.0, 2.0, (30, 3))
    paths = {}
    for name, truth in (("native", true), ("640", true), ("other-rig", true + 0.5)):
        paths[name] = tmp_path / f"{name}.parquet"
        pq.write_table(predictions_table(ids, truth + 0.1, truth, "test"), paths[name])
    assert same_test_poses(paths["native"], paths["640"])
    assert not same_test_poses(paths["native"], paths["other-rig"])
