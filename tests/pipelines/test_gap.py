"""make gap's report: intervals beside every figure, and one ratio per factor."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.pipelines.gap import VARIANTS, main, summary, write_report


def _scored(tmp_path, key: str, true: np.ndarray, scales: dict[str, float]) -> dict:
    """Each model's summary row (gap.summary) of predictions off the truth by ``scales`` m."""
    rows = {}
    for model, scale in scales.items():
        offsets = np.random.default_rng(len(key) + len(model)).normal(0, scale, true.shape)
        path = tmp_path / f"{key}-{model}.parquet"
        pq.write_table(predictions_table(np.arange(len(true)), true + offsets, true, "test"), path)
        distance = np.linalg.norm(offsets, axis=1)
        entry = {"overall": {"count": len(true), "rmse_m": float(np.sqrt(np.mean(distance**2))),
                             "median_m": float(np.median(distance)), "p95_m": 1.0,
                             "rmse_x_m": 0.1, "rmse_y_m": 0.1, "rmse_z_m": 0.1}}  # fmt: skip
        rows[model] = summary(entry, path)
    return rows


def _variant(tmp_path, key: str, data: str, error_m: float) -> dict:
    # Each rig's plan draws its own poses; one plan rendered twice (the 640 pipeline) has one.
    true = np.random.default_rng(len(data)).normal(15.0, 2.0, (40, 3))
    rows = _scored(tmp_path, key, true, {"cnn": error_m, "classical": 0.1})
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


def _sequence_rows(tmp_path, key: str, error_m: float) -> dict:
    """A variant's three last-frame rows on 30 test sequences of its own rig."""
    true = np.random.default_rng(len(key) % 2).normal(15.0, 2.0, (30, 3))
    scales = {"cnn_lstm": error_m, "cnn_last_frame": 2 * error_m, "classical_last_frame": 0.1}
    rows = _scored(tmp_path, key, true, scales)
    return {"sequences": f"rnn-{key}", "lstm_fit": {"best_epoch": 9}, **rows}


def test_the_cnn_lstm_rows_get_their_table_their_factors_and_their_records(tmp_path):
    old = {**_variant(tmp_path, "old-rig-mirror", "old", 0.8),
           **_sequence_rows(tmp_path, "old-rig-mirror", 0.6)}  # fmt: skip
    fitted = {**_variant(tmp_path, "fitted-rig-mirror", "fitted", 0.4),
              **_sequence_rows(tmp_path, "fitted-rig-mirror", 0.3)}  # fmt: skip
    pending = _variant(tmp_path, "fitted-rig-640-mirror", "fitted", 0.38)  # its CNN-LSTM not yet
    text = write_report(tmp_path / "report", [old, fitted, pending], 1.0).read_text()
    saved = json.loads((tmp_path / "report" / "report-train1.json").read_text())
    assert len(saved["factors"]["cnn"]) == 2  # every CNN is chained
    (lstm,) = saved["factors"]["cnn_lstm"]  # only the variants whose CNN-LSTM is done
    assert lstm["to"] == fitted["label"] and not lstm["paired"]
    assert lstm["ratio"] == pytest.approx(fitted["cnn_lstm"]["rmse_m"] / old["cnn_lstm"]["rmse_m"])
    assert "## The CNN-LSTM, on each variant's sequence set" in text
    assert "`rnn-old-rig-mirror`" in text and "CNN-LSTM Transfer-train" in text
    assert "## The sequences' last frames, one factor at a time" in text
    from stereo_lightning.pipelines.gap import benchmark_records

    names = {r["name"] for r in benchmark_records([old, fitted, pending], 1.0)}
    assert "gap_train1_old_rig_mirror_cnn_lstm_test_rmse_m" in names
    assert "gap_train1_fitted_rig_mirror_cnn_last_frame_test_median_high_m" in names
    assert "gap_train1_fitted_rig_640_mirror_cnn_test_rmse_m" in names
    assert "gap_train1_fitted_rig_640_mirror_cnn_lstm_test_rmse_m" not in names
    # The default quarter keeps its names: the two sizes' figures sit side by side.
    quarter = {r["name"] for r in benchmark_records([old, fitted, pending], 0.25)}
    assert "gap_fitted_rig_640_mirror_cnn_test_rmse_m" in quarter and not names & quarter


def test_the_cnn_lstm_starts_from_its_variants_cnn_and_shares_the_curves_whole_split_run(
    tmp_path, monkeypatch
):
    """At the whole split the fitted rig's CNN-LSTM is make curve's run (one name, one fit);
    at a fraction it starts from that fraction's CNN, so it gets a name of its own."""
    from stereo_lightning.pipelines import gap

    assert gap.lstm_fit_name("fitted-rig-mirror", 1.0, 1.0) == (
        "cnn-lstm-fitted-rig-mirror-train1.0000"
    )
    assert gap.lstm_fit_name("fitted-rig-mirror", 0.25, 0.25) == (
        "cnn-lstm-fitted-rig-mirror-train0.2500-cnn0.2500"
    )
    asked = {}

    def fit(s, name, recipe, data, epochs, extra):
        asked["fit"] = (name, recipe, data.name, epochs, list(extra))
        return tmp_path / "runs" / name / "run"

    def predict(s, name, run_dir, extra=()):
        asked.setdefault("predict", []).append((name, run_dir.parent.name, list(extra)))
        return tmp_path / f"{name}.parquet"

    labels = list(gap.SEQUENCE_MODELS.values())
    report = {"models": [{"label": label, "overall": {}} for label in labels]}
    monkeypatch.setattr(gap, "render", lambda s, config, count: tmp_path / config)
    from stereo_lightning.pipelines import runs

    monkeypatch.setattr(runs, "dataset_name", lambda data: data.name)
    monkeypatch.setattr(gap, "fit", fit)
    monkeypatch.setattr(gap, "predict", predict)
    monkeypatch.setattr(gap, "best_checkpoint", lambda run: run / "checkpoints" / "best.ckpt")
    monkeypatch.setattr(gap, "classical", lambda s, data, name, last_frames: tmp_path / name)
    monkeypatch.setattr(gap, "evaluate", lambda s, data, entries: report)
    monkeypatch.setattr(gap, "summary", lambda entry, path: {"predictions": str(path)})
    monkeypatch.setattr(gap, "run_summary", lambda run: {"best_epoch": 3})
    s = gap.settings(tmp_path / "out", tmp_path / "runs", tmp_path / "datasets", 1)
    variant = next(v for v in gap.VARIANTS if v.key == "old-rig-mirror")
    found = gap.run_sequences(s, variant, 0.25)
    name, recipe, data, epochs, extra = asked["fit"]
    assert name == "cnn-lstm-old-rig-mirror-train0.2500-cnn0.2500"
    assert data == "rnn-12-20-medium-hfov90" and epochs == gap.LSTM_MAX_EPOCHS
    assert recipe == "transfer-train-warmup"  # make reproduce's CNN-LSTM recipe
    cnn = extra[extra.index("--model.init_args.cnn_checkpoint") + 1]
    assert cnn.endswith("old-rig-mirror-train0.2500/run/checkpoints/best.ckpt")
    assert extra[extra.index("--data.init_args.train_fraction") + 1] == "0.25"
    (last_frame,) = [p for p in asked["predict"] if p[0].endswith("-last-frame")]
    assert last_frame[1] == "old-rig-mirror-train0.2500"  # the variant's own CNN
    assert "--data.init_args.last_frame_only" in last_frame[2]
    assert found["sequences"] == "rnn-12-20-medium-hfov90"
    assert set(gap.SEQUENCE_MODELS) <= set(found)


def test_two_factors_measured_alone_are_set_against_their_joint_change_off_the_chain(tmp_path):
    """The fitted rig under the thesis's recipe is no step of the chain (whose ratios multiply
    to its total by construction); with it the recipe and the rig are each measured alone from
    the 90° thesis base, and their product is compared with the change both made at once."""
    from stereo_lightning.pipelines.gap import interaction

    results = [
        _variant(tmp_path, "old-rig-thesis", "old", 1.0),
        _variant(tmp_path, "old-rig-mirror", "old", 0.8),
        _variant(tmp_path, "fitted-rig-mirror", "fitted", 0.4),
        _variant(tmp_path, "fitted-rig-thesis", "fitted", 0.6),
    ]
    text = write_report(tmp_path / "report", results, 1.0).read_text()
    saved = json.loads((tmp_path / "report" / "report-train1.json").read_text())
    chained = [f["to"] for f in saved["factors"]["cnn"]]
    assert chained == [results[1]["label"], results[2]["label"]]  # the cross-check is left out
    rmse = {r["variant"]: r["cnn"]["rmse_m"] for r in results}
    found = interaction(results)
    base = rmse["old-rig-thesis"]
    product = (rmse["old-rig-mirror"] / base) * (rmse["fitted-rig-thesis"] / base)
    assert found["product"] == pytest.approx(product)
    assert found["together"] == pytest.approx(rmse["fitted-rig-mirror"] / base)
    assert found["mismatch"] == pytest.approx(product / found["together"] - 1)
    assert "## Two factors, each alone and together" in text
    assert f"{100 * found['mismatch']:+.1f} % off the joint change" in text
    assert interaction(results[:3]) is None  # without the cross-check, no such line
    assert "## Two factors" not in write_report(tmp_path / "three", results[:3], 1.0).read_text()
