"""scripts/ship_estimator.py: what it takes from each finish's reports into the weights."""

import json

import numpy as np

from stereo_lightning.evaluation.predictions import predictions_table
from tests.helpers import load_script

ship = load_script("scripts/ship_estimator.py")


def a_finish(folder, size, temperatures, slope, averaging_weights=None):
    """One finish's report folder as make keypoints writes it, reduced to what is read;
    with ``averaging_weights``, its averaged row and the weights beside its file too."""
    predictions = folder / "predictions"
    predictions.mkdir(parents=True)
    keypoints = predictions / "keypoint-train1.0000.parquet"
    n = 40
    sigma = np.linspace(0.1, 0.5, n)
    table = predictions_table(np.arange(n), np.zeros((n, 3)), np.zeros((n, 3)), ["val"] * n,
                              extra={"low_confidence": np.zeros(n, dtype=bool),
                                     **{f"sigma_{a}_m": sigma for a in "xyz"}})  # fmt: skip
    import pyarrow.parquet as pq

    pq.write_table(table, keypoints)
    debiased = predictions / "hybrid-keypoint-train1.0000-trust0.800-debiased.parquet"
    fit = {"slope": [slope, 0.0, 0.0], "offset_m": [0.01, 0.0, 0.0], "pairs": 30}
    debiased.with_suffix(".bias.json").write_text(json.dumps(fit))
    row = {"count": 500, "rmse_m": 0.05, "median_m": 0.03, "p95_m": 0.08,
           "rmse_interval_m": [0.04, 0.06], "median_interval_m": [0.02, 0.04]}  # fmt: skip
    result = {
        "scored_on": f"set-{size}",
        "fit": {"best_epoch": 20, "precision": "bf16-mixed"},
        "models": {ship.KEYPOINT_LABEL: {**row, "predictions": str(keypoints)},
                   ship.DEBIASED_LABEL: {**row, "predictions": str(debiased)}},
    }  # fmt: skip
    if averaging_weights is not None:
        averaged = debiased.with_name(f"{debiased.stem}-fused.parquet")
        averaged.with_suffix(".weights.json").write_text(
            json.dumps({"method": "axis", "second_weight": averaging_weights, "fit_split": "val"})
        )  # fmt: skip
        result["models"][ship.AVERAGED_LABEL] = {**row, "rmse_m": 0.04,
                                                 "predictions": str(averaged)}  # fmt: skip
    (folder / "report.json").write_text(json.dumps(result))
    width, height = map(int, size.split("x"))
    evaluated = {
        "rig": {"resolution": [width, height]},
        "models": [{"label": label, "calibration": {"calibrated": {"temperature": t}}}
                   for label, t in temperatures.items()],
    }  # fmt: skip
    (folder / f"set-{size}").mkdir()
    (folder / f"set-{size}" / "report.json").write_text(json.dumps(evaluated))
    return folder


def test_each_finish_keeps_its_own_bias_and_temperature_and_the_key_points_theirs(tmp_path):
    low = a_finish(tmp_path / "a", "320x180",
                   {ship.KEYPOINT_LABEL: 1.5, ship.DEBIASED_LABEL: 2.0}, 0.007)  # fmt: skip
    high = a_finish(tmp_path / "b", "640x360",
                    {ship.KEYPOINT_LABEL: 9.0, ship.DEBIASED_LABEL: 3.0}, 0.004)  # fmt: skip
    meta = ship.ship_metadata([low, high], {"name": "set"}, tmp_path / "best.ckpt")
    assert meta["keypoint_sigma_temperature"] == 1.5  # the first folder's: one network
    assert meta["finishes"]["320x180"]["sigma_temperature"] == 2.0
    assert meta["finishes"]["640x360"]["icp_bias"]["slope"] == [0.004, 0.0, 0.0]
    norm = np.sqrt(3) * np.linspace(0.1, 0.5, 40)
    assert meta["trust_sigma_m"] == np.quantile(norm, 0.95)
    card = ship.model_card_markdown(meta)
    assert "| SGBM + ICP at 640x360 | SGBM + ICP, key-point start, bias off | 500 |" in card
    assert "5.0 [4.0, 6.0]" in card


def test_a_finish_that_scored_the_average_ships_its_weights_and_temperature(tmp_path):
    low = a_finish(tmp_path / "a", "320x180",
                   {ship.KEYPOINT_LABEL: 1.5, ship.DEBIASED_LABEL: 2.0}, 0.007)  # fmt: skip
    temperatures = {ship.KEYPOINT_LABEL: 1.5, ship.DEBIASED_LABEL: 3.0,
                    ship.AVERAGED_LABEL: [1.1, 1.2, 1.3]}  # fmt: skip
    high = a_finish(tmp_path / "b", "640x360", temperatures, 0.004, [0.3, 0.6, 0.4])
    meta = ship.ship_metadata([low, high], {"name": "set"}, tmp_path / "best.ckpt")
    assert "averaging" not in meta["finishes"]["320x180"]  # that folder did not score it
    assert meta["finishes"]["640x360"]["averaging"] == {
        "method": "axis",
        "second_weight": [0.3, 0.6, 0.4],
        "sigma_temperature": [1.1, 1.2, 1.3],
    }
    card = ship.model_card_markdown(meta)
    assert "| SGBM + ICP at 640x360 | SGBM + ICP and key points, averaged per axis | 500 |" in card
    assert "| SGBM + ICP at 640x360 | SGBM + ICP, key-point start, bias off | 500 |" in card
    assert "At 640x360 the hybrid's answer is averaged" in card and "0.30 / 0.60 / 0.40" in card


def test_the_live_figures_and_where_the_finish_was_fitted_are_on_the_card(tmp_path):
    high = a_finish(tmp_path / "b", "640x360",
                    {ship.KEYPOINT_LABEL: 1.5, ship.DEBIASED_LABEL: 3.0}, 0.004)  # fmt: skip
    meta = ship.ship_metadata([high], {"name": "set"}, tmp_path / "best.ckpt")
    row = {"count": 500, "rmse_m": 0.061, "median_m": 0.034, "p95_m": 0.12,
           "rmse_interval_m": [0.055, 0.067], "median_interval_m": [0.032, 0.036],
           "coverage_1sigma": 0.68, "coverage_2sigma": 0.95}  # fmt: skip
    meta["model_card"]["live_test"] = {"640x360": {"hybrid": row, "averaged": row,
                                                   "icp_share": 0.84}}  # fmt: skip
    meta["finishes"]["640x360"]["fitted_on"] = {"path": "live", "pairs": 574, "data": "set-640"}
    card = ship.model_card_markdown(meta)
    assert "| SGBM + ICP at 640x360 | hybrid (`--no-average`) | 500 | 6.1 [5.5, 6.7] |" in card
    assert "| 68 / 95 % | 84 % |" in card
    assert "own answers to 574 validation pairs of `set-640`" in card
