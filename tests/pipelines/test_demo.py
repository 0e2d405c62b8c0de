"""make demo's results table: our numbers in cm beside the thesis's, one row per model."""

import json

from stereo_lightning.pipelines import demo


def model_entry(label, rmse_m, latency_ms=None):
    overall = {"count": 20, "rmse_m": rmse_m, "r2": 0.5}
    overall |= {f"rmse_{axis}_m": rmse_m / 2 for axis in "xyz"}
    entry = {"label": label, "overall": overall}
    if latency_ms is not None:
        entry["latency"] = {"median_ms": latency_ms}
    return entry


def fake_reports():
    return {
        demo.SPHERE: {"models": [model_entry("SVR", 1.5)]},
        demo.PAIRS: {
            "models": [model_entry("YOLO-inspired CNN", 0.25), model_entry("SGBM + ICP", 0.2, 90)]
        },
        demo.SEQUENCES: {
            "models": [
                model_entry("CNN-LSTM Transfer-train", 0.5),
                model_entry("YOLO-inspired CNN, last frame", 0.6),
                model_entry("CNN-LSTM streaming, fp32", 0.5, 48.0),
                model_entry("CNN-LSTM streaming, int8", 0.52, 41.0),
            ]
        },
    }


def test_rows_give_centimetres_latency_and_the_thesis_beside_each_model():
    rows = {
        row[0]: row for row in demo.table_rows(fake_reports(), {"yolo": 19.5, "cnn_lstm": None})
    }
    assert list(rows) == [
        "SVR",
        "YOLO-inspired CNN",
        "SGBM + ICP",
        "CNN-LSTM Transfer-train",
        "YOLO-inspired CNN, last frame",
        "CNN-LSTM streaming, fp32",
        "CNN-LSTM streaming, int8",
    ]
    yolo = rows["YOLO-inspired CNN"]
    assert yolo[1] == demo.PAIRS and yolo[3] == "25.0" and yolo[4] == "12.5 / 12.5 / 12.5"
    assert yolo[6] == "19.5" and "8.36 cm" in yolo[7]
    assert rows["SGBM + ICP"][6] == "90.0"  # from the prediction file's latency column
    assert rows["CNN-LSTM Transfer-train"][6] == "—"
    assert rows["CNN-LSTM streaming, int8"][3] == "52.0"
    assert rows["CNN-LSTM streaming, int8"][6] == "41.0"


def test_the_report_says_how_small_the_run_was(tmp_path):
    datasets = tmp_path / "datasets"
    for name in (demo.SPHERE, demo.PAIRS, demo.SEQUENCES):
        (datasets / name).mkdir(parents=True)
        card = {"frames": 240, "camera": {"resolution": [320, 180]}}
        (datasets / name / "dataset.json").write_text(json.dumps(card))
    settings = demo.Settings(tmp_path / "out", tmp_path / "runs", datasets, 10, 4, 2, [])
    settings.out.mkdir()
    table = demo.write_report(fake_reports(), {"yolo": 19.5}, {"fit SVR": 60.0}, settings)
    text = (settings.out / "report.md").read_text()
    assert table in text
    assert f"{demo.PAIRS}: 240 frames at 320×180" in text
    assert "at most 10 epochs" in text and "training seed 0" in text
    assert "**The CNN-LSTM earns its frames in this run**: 50.0 cm" in text
    assert "60.0 cm for the CNN it started from on the same 20 last frames (beaten)" in text
    saved = json.loads((settings.out / "report.json").read_text())
    assert saved["latency_ms"] == {"yolo": 19.5} and saved["timings_s"] == {"fit SVR": 60.0}


def test_a_cnn_lstm_no_better_than_its_cnn_or_the_mean_is_said_not_to_earn_its_frames():
    reports = fake_reports()
    lstm = reports[demo.SEQUENCES]["models"][0]["overall"]
    lstm["rmse_m"] = 0.7  # worse than the CNN's 0.6 on the same last frames
    text = demo.lstm_verdict(reports)
    assert "does not earn its frames" in text and "(not beaten)" in text
    lstm["rmse_m"], lstm["r2"] = 0.4, -0.1  # better than the CNN, worse than the mean
    text = demo.lstm_verdict(reports)
    assert "does not earn its frames" in text and "R² 0: not beaten" in text


def test_the_shipped_estimators_rows_join_the_pairs_table_where_the_weights_are(
    tmp_path, monkeypatch
):
    reports = fake_reports()
    labels = [label for label, _ in demo.ESTIMATOR_ROWS.values()]
    reports[demo.PAIRS]["models"] += [model_entry(labels[0], 0.04, 35.0),
                                      model_entry(labels[1], 0.11, 20.0)]  # fmt: skip
    rows = {row[0]: row for row in demo.table_rows(reports, {})}
    assert rows[labels[0]][3] == "4.0" and rows[labels[0]][6] == "35.0"
    assert rows[labels[1]][7] == "—"  # no thesis figure beside it
    assert labels[0] not in {r[0] for r in demo.table_rows(fake_reports(), {})}

    # Without weights nothing runs and the report says why; with them, one estimate a row.
    settings = demo.Settings(tmp_path / "out", tmp_path / "runs", tmp_path, 10, 4, 2, [])
    monkeypatch.setattr(demo, "SHIPPED_WEIGHTS", tmp_path / "none.npz")
    assert demo.shipped_estimator(tmp_path / "pairs", settings, {}) == {}
    assert "rows are missing" in demo.estimator_note(settings)
    ran = []
    monkeypatch.setattr(demo, "SHIPPED_WEIGHTS", tmp_path / "w.npz")
    (tmp_path / "w.npz").write_bytes(b"")
    monkeypatch.setattr(demo, "run", lambda name, args, log: ran.append(args) or 1.0)
    found = demo.shipped_estimator(tmp_path / "pairs", settings, {})
    assert list(found) == labels
    assert [a[a.index("--finish") + 1] for a in ran[:2]] == ["sgbm-icp", "none"]
    assert "scripts/estimate_figure.py" in ran[2]
    assert "estimate.png" in demo.estimator_note(settings)
