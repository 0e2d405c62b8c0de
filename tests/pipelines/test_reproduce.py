"""make reproduce: the learning-curve fit, the report's tables and verdicts, its records."""

import json
import math

import pytest

from stereo_lightning.errors import InputError
from stereo_lightning.pipelines import formatting, reproduce, reproduce_report, runs, scoring
from stereo_lightning.testing import write_card_only


def test_the_learning_curve_fit_recovers_a_power_law_and_where_it_reaches_the_target():
    sizes = [200, 800, 3200]
    points = [(n, 5.0 * n**-0.4) for n in sizes]
    fit = scoring.fit_learning_curve(points, target_m=0.1)
    assert fit["exponent"] == pytest.approx(-0.4)
    assert fit["prefactor_m"] == pytest.approx(5.0)
    assert fit["size_at_target"] == pytest.approx((0.1 / 5.0) ** (1 / -0.4))


def test_a_curve_that_does_not_fall_never_reaches_the_target():
    fit = scoring.fit_learning_curve([(100, 1.0), (400, 1.2)], target_m=0.1)
    assert fit["exponent"] > 0 and fit["size_at_target"] is None
    assert scoring.fit_learning_curve([(100, 1.0)], 0.1)["exponent"] is None


def overall(rmse, median=None):
    row = {"count": 10, "rmse_m": rmse, "median_m": median or rmse / 2, "p95_m": rmse * 2}
    row |= {"r2": 0.9} | {f"rmse_{a}_m": rmse / math.sqrt(3) for a in "xyz"}
    return row | {"rmse_pooled_m": rmse / math.sqrt(3), "rmse_axis_mean_m": rmse / math.sqrt(3)}


def test_table_rows_are_centimetres_with_median_and_p95():
    text = reproduce_report.table([("CNN", overall(0.5, 0.2), "8.36 cm")])
    row = text.splitlines()[2]
    assert row.startswith("| CNN | 10 | 50.0 | 28.9 / 28.9 / 28.9 | 20.0 | 100.0 | 0.900 |")
    assert "8.36 cm" in row


def test_the_verdict_says_who_wins_and_by_how_much():
    assert "beats" in reproduce_report.verdict(
        0.4, 0.8, "A", "B"
    ) and "2.00×" in reproduce_report.verdict(0.4, 0.8, "A", "B")
    losing = reproduce_report.verdict(1.2, 0.6, "A", "B")
    assert "does not beat" in losing and "2.00× higher" in losing


def test_benchmark_records_carry_the_issue_names_machine_and_precision():
    result = {
        "scale": "medium",
        "precision": "bf16-mixed",
        "pairs": {"yolo": overall(0.5), "sgbm_icp": overall(0.6)},
        "sequences": {"cnn_lstm": overall(0.3), "cnn_last_frame": overall(0.4)},
        "learning_curve": {"exponent": -0.4},
        "rig_hfov_deg": 70.0,
    }
    records = {r["name"]: r for r in reproduce.benchmark_records(result)}
    for name in (
        "reproduce_yolo_test_rmse_m",
        "reproduce_sgbm_icp_test_rmse_m",
        "reproduce_cnn_lstm_test_rmse_m",
        "reproduce_cnn_last_frame_test_rmse_m",
        "reproduce_curve3_exponent",
    ):
        assert records[name]["precision"] == "bf16-mixed" and records[name]["machine"]
        assert records[name]["command"] == "make reproduce"
    assert records["reproduce_cnn_lstm_test_rmse_m"]["value"] == 0.3
    assert records["reproduce_yolo_test_rmse_pooled_m"]["value"] == pytest.approx(0.5 / 3**0.5)
    assert all(r["rig_hfov_deg"] == 70.0 for r in records.values())
    assert not any("size_pairs_needed" in name for name in records)  # no fit, no size
    result["learning_curve"] = {
        "exponent": -0.4, "size_at_target": 490_000.0,
        "interval": {"exponent": [-0.43, -0.39], "size_at_target": [350_000.0, 710_000.0]},
        "pooled": {"target_m": 0.1448, "size_at_target": 120_000.0,
                   "interval": [90_000.0, 160_000.0]},
    }  # fmt: skip
    records = {r["name"]: r["value"] for r in reproduce.benchmark_records(result)}
    stem = "reproduce_curve3_thesis_size_pairs_needed"
    assert [records[f"{stem}{end}"] for end in ("", "_low", "_high")] == [490e3, 350e3, 710e3]
    assert [records[f"{stem}_pooled{end}"] for end in ("", "_low", "_high")] == [120e3, 90e3, 160e3]


def test_the_pose_row_gives_the_issue_records_and_its_section():
    rotation = {f"{n}_rmse_deg": 1.0 for n in ("roll", "pitch", "yaw")}
    rotation |= {"rotation_rmse_deg": 2.0, "rotation_median_deg": 1.5, "rotation_p95_deg": 4.0}
    zero = {**rotation, "rotation_rmse_deg": 5.0}
    calibration = {"temperature": 1.4, "coverage_1sigma": 0.69, "coverage_2sigma": 0.95,
                   "nll": -0.2}  # fmt: skip
    report = {"models": [
        {"label": reproduce.POSE_LABEL, "overall": overall(0.6), "attitude": rotation,
         "zero_rotation": zero, "calibration": {"raw": {**calibration, "temperature": 1.0},
                                                "calibrated": calibration}},
        {"label": "SGBM + ICP", "overall": overall(0.9), "attitude": {**rotation,
                                                                      "rotation_rmse_deg": 3.0}},
    ]}  # fmt: skip
    pose = reproduce.pose_summary(report)
    result = {
        "scale": "medium", "precision": "bf16-mixed", "pose": pose,
        "pairs": {"yolo": overall(0.5), "sgbm_icp": overall(0.6)},
        "sequences": {"cnn_lstm": overall(0.3), "cnn_last_frame": overall(0.4)},
        "learning_curve": {"exponent": -0.4},
    }  # fmt: skip
    records = {r["name"]: r["value"] for r in reproduce.benchmark_records(result)}
    assert records["reproduce_pose_rotation_error_deg"] == 2.0
    assert records["reproduce_pose_zero_rotation_error_deg"] == 5.0
    assert records["reproduce_icp_rotation_error_deg"] == 3.0
    assert records["reproduce_pose_coverage_1sigma"] == 0.69  # after calibration
    text = reproduce_report.pose_section(pose)
    assert "predicting zero rotation | 5.00" in text and "calibrated on validation | 1.40" in text


def test_the_learning_curve_plot_is_written(tmp_path):
    points = [(200, 2.0), (800, 1.2), (3200, 0.8)]
    fit = scoring.fit_learning_curve(points, 0.0836)
    reproduce.plot_learning_curve(points, fit, 0.6, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 10_000


def test_settings_name_datasets_by_seed(tmp_path):
    s = runs.Settings("small", runs.SCALES["small"], 7, tmp_path, tmp_path, tmp_path, 1)
    assert s.dataset("rnn-12-20-small").name == "rnn-12-20-small-seed7"
    s = runs.Settings("small", runs.SCALES["small"], None, tmp_path, tmp_path, tmp_path, 1)
    assert s.dataset("rnn-12-20-small").name == "rnn-12-20-small"


@pytest.fixture
def recorded_steps(monkeypatch):
    calls = []
    monkeypatch.setattr(
        runs, "run_step", lambda name, args, log, program: calls.append(args) or 1.5
    )
    return calls


def settings(tmp_path):
    return runs.Settings(
        "small", runs.SCALES["small"], None, tmp_path / "out", tmp_path / "runs",
        tmp_path / "datasets", 1,
    )  # fmt: skip


def fake_data(tmp_path):
    data = tmp_path / "datasets" / "pairs"
    data.mkdir(parents=True)
    write_card_only(data, {"name": "pairs"})
    return data


def test_a_fit_trains_into_a_fixed_folder_and_continues_from_last_ckpt(tmp_path, recorded_steps):
    s, data = settings(tmp_path), fake_data(tmp_path)
    run_dir = runs.fit(s, "yolo-thesis", "yolo-cfg", data, 5)
    first = recorded_steps[-1]
    assert run_dir == s.runs / "yolo-thesis" / "run" and (run_dir / runs.FIT_DONE).exists()
    assert first[first.index("--trainer.logger.init_args.version") + 1] == "run"
    assert first[first.index("--data.init_args.dataset_name") + 1] == "pairs"
    assert "--ckpt_path" not in first

    runs.fit(s, "yolo-thesis", "yolo-cfg", data, 5)  # finished: nothing runs
    assert len(recorded_steps) == 1

    (run_dir / runs.FIT_DONE).unlink()  # as if killed mid-fit
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "checkpoints" / "last.ckpt").write_bytes(b"")
    runs.fit(s, "yolo-thesis", "yolo-cfg", data, 5)
    resumed = recorded_steps[-1]
    assert resumed[resumed.index("--ckpt_path") + 1] == str(run_dir / "checkpoints" / "last.ckpt")
    assert "--trainer.precision" not in resumed  # no saved config: the CPU's default
    timings = json.loads((s.out / runs.TIMINGS).read_text())
    assert timings == {"train yolo-thesis": 3.0}  # summed over both invocations

    # Begun in fp32 on a machine without AMX, continued on one with it: still fp32.
    (run_dir / runs.FIT_DONE).unlink()
    (run_dir / "config.yaml").write_text("trainer:\n  precision: 32-true\n")
    runs.fit(s, "yolo-thesis", "yolo-cfg", data, 5)
    again = recorded_steps[-1]
    assert again[again.index("--trainer.precision") + 1] == "32-true"


def test_a_run_folder_begun_on_another_dataset_is_refused_not_reused(tmp_path, recorded_steps):
    """A job whose render config changed would otherwise keep the old data's fit as done."""
    s, data = settings(tmp_path), fake_data(tmp_path)
    run_dir = runs.fit(s, "yolo-mirror", "yolo-cfg", data, 5)
    (run_dir / "config.yaml").write_text("data:\n  init_args:\n    dataset_name: pairs\n")
    assert runs.fit(s, "yolo-mirror", "yolo-cfg", data, 5) == run_dir  # the same data: kept
    other = tmp_path / "datasets" / "pairs-640"
    other.mkdir()
    write_card_only(other, {"name": "pairs-640"})
    with pytest.raises(InputError, match="trained on pairs, not pairs-640; move it away"):
        runs.fit(s, "yolo-mirror", "yolo-cfg", other, 5)
    (run_dir / runs.FIT_DONE).unlink()  # nor continued from its last.ckpt
    with pytest.raises(InputError, match="trained on pairs"):
        runs.fit(s, "yolo-mirror", "yolo-cfg", other, 5)
    assert len(recorded_steps) == 1


def test_renders_resume_and_pass_the_seed(tmp_path, recorded_steps):
    s, data = settings(tmp_path), fake_data(tmp_path)
    s.seed = 7
    (s.datasets / "cnn-12-20-bg-rot-boom-small-seed7").mkdir()
    (s.datasets / "cnn-12-20-bg-rot-boom-small-seed7" / "dataset.json").write_text("{}")
    out = runs.render(s, "cnn-12-20-bg-rot-boom-small", 96)
    args = recorded_steps[-1]
    assert out.name == "cnn-12-20-bg-rot-boom-small-seed7" and "--resume" in args
    assert args[args.index("--seed") + 1] == "7" and args[args.index("--count") + 1] == "96"
    assert data.exists()


def test_the_learning_curves_interval_comes_from_each_points_test_predictions(tmp_path):
    import numpy as np
    import pyarrow.parquet as pq

    from stereo_lightning.evaluation.predictions import predictions_table
    from stereo_lightning.pipelines.reproduce import SCALES, Settings, learning_curve_interval

    s = Settings("small", SCALES["small"], None, tmp_path, tmp_path, tmp_path, 1)
    (tmp_path / "predictions").mkdir()
    ids, true = np.arange(60), np.zeros((60, 3))
    rng = np.random.default_rng(0)
    points = []
    for fraction, size, error in ((0.25, 100, 2.0), (1.0, 400, 1.0)):
        name = "yolo-mirror" if fraction == 1.0 else f"yolo-mirror-train{fraction:.4f}"
        offsets = rng.normal(0, error, (60, 3))
        pq.write_table(predictions_table(ids, offsets, true, "test"),
                       tmp_path / "predictions" / f"{name}.parquet")  # fmt: skip
        points.append((size, float(np.sqrt(np.mean(np.sum(offsets**2, axis=1))))))
    found = learning_curve_interval(s, "mirror", [0.25, 1.0], points)
    low, high = found["exponent"]
    b = np.polyfit(np.log([100, 400]), np.log([p[1] for p in points]), 1)[0]
    assert low <= b <= high and high < 0
    assert learning_curve_interval(s, "thesis", [0.25, 1.0], points) is None  # no such files


def fake_run(run_dir, epoch: int, val_rmse: float, fraction: float = 1.0):
    import yaml

    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "checkpoints" / f"best_epoch{epoch:03d}_val_rmse{val_rmse:.4f}.ckpt").touch()
    config = {"trainer": {"precision": "32-true"}, "data": {"init_args": {}}}
    if fraction != 1.0:
        config["data"]["init_args"]["train_fraction"] = fraction
    (run_dir / "config.yaml").write_text(yaml.safe_dump(config))
    return run_dir


def test_the_report_is_built_from_the_runs_and_written_by_id(tmp_path):
    """The whole report from the files a reproduction leaves: run folders, prediction files,
    the evaluation reports; its rows found by short id, its text from the result alone."""
    import numpy as np
    import pyarrow.parquet as pq

    from stereo_lightning.evaluation.predictions import predictions_table
    from stereo_lightning.testing.fake_dataset import write_fake_dataset

    pairs = write_fake_dataset(tmp_path / "pairs", name="pairs", splits={"train": 16, "val": 4,
                                                                         "test": 8})  # fmt: skip
    sequences = write_fake_dataset(tmp_path / "seqs", name="seqs", kind="sequence",
                                   splits={"train": 4, "val": 2, "test": 2})  # fmt: skip
    s = reproduce.Settings("medium", reproduce.SCALES["medium"], None, tmp_path / "out",
                           tmp_path / "runs", tmp_path, 1)  # fmt: skip
    cnn_runs = {
        "thesis": fake_run(s.runs / "yolo-thesis" / "run", 30, 2.1),
        "mirror": fake_run(s.runs / "yolo-mirror" / "run", 26, 1.6),
    }
    curve_runs = {1.0: cnn_runs["mirror"]}
    for fraction, rmse in ((1 / 16, 3.0), (1 / 4, 2.2)):
        name = f"yolo-mirror-train{fraction:.4f}"
        curve_runs[fraction] = fake_run(s.runs / name / "run", 12, rmse, fraction)
    fake_run(s.runs / "cnn-lstm" / "run", 7, 0.5)
    (s.out / "predictions").mkdir(parents=True)
    ids, true = np.arange(8), np.zeros((8, 3))
    flags = {"low_confidence": np.array([1, 0, 0, 0, 0, 0, 0, 1]), "failed": np.eye(8)[0]}
    pq.write_table(predictions_table(ids, np.full((8, 3), 0.1), true, "test", extra=flags),
                   s.out / "predictions" / "classical-pairs.parquet")  # fmt: skip
    labels = formatting.ROW_LABELS
    pair_report = {"models": [
        {"label": labels["yolo-thesis"], "overall": overall(2.0)},
        {"label": labels["yolo-mirror"], "overall": overall(1.5)},
        {"label": labels["sgbm-icp"], "overall": overall(1.75, 0.115)},
        {"label": formatting.curve_label(1 / 16), "overall": overall(3.1)},
        {"label": formatting.curve_label(1 / 4), "overall": overall(2.3)},
    ]}  # fmt: skip
    sequence_report = {"models": [
        {"label": labels["cnn-lstm"], "overall": overall(0.54)},
        {"label": labels["cnn-last-frame"], "overall": overall(0.9)},
        {"label": labels["sgbm-icp-last-frame"], "overall": overall(1.2)},
    ]}  # fmt: skip
    result = reproduce.build_results(
        s, pairs, sequences, pair_report, sequence_report, cnn_runs, "mirror", curve_runs
    )
    assert result["pairs"]["yolo"]["rmse_m"] == 1.5 and result["pairs"]["chosen_recipe"] == "mirror"
    assert result["pairs"]["sgbm_icp_unflagged"]["flagged"] == 2
    assert result["pairs"]["sgbm_icp_unflagged"]["failed"] == 1
    assert [row["pairs"] for row in result["learning_curve"]["rows"]] == [1, 4, 16]
    assert result["learning_curve"]["exponent"] < 0
    assert result["sequences"]["splits"] == {"train": 4, "val": 2, "test": 2}
    text = reproduce.format_report(result)
    assert f"| {labels['yolo-mirror']} | 10 | 150.0 |" in text
    assert "**The YOLO-inspired CNN (mirror recipe) beats SGBM + ICP**" in text
    assert "SGBM + ICP flags 2 of 10 test pairs low-confidence (1 with too few" in text
    assert (
        "mirror 160.0 cm at epoch 26" in text and "Best epoch 7 (validation RMSE 50.0 cm)" in text
    )
    assert "| 16 | 150.0 |" in text and "(16 train / 4 val /\n8 test pairs)" in text
    reproduce.write_report(s, result)
    assert (s.out / "report.md").read_text() == text
    assert json.loads((s.out / "report.json").read_text())["pairs"]["yolo"]["rmse_m"] == 1.5
    assert (s.out / "learning_curve.png").stat().st_size > 10_000


class StopAtTheThesisCNN(Exception):
    pass


def test_the_key_points_are_fitted_and_scored_before_the_thesis_cnn_is_trained(
    tmp_path, monkeypatch
):
    """The shipped estimator's reports come first (scripts/ship_estimator.py reads them), its
    sequences' rows (the tracker's) with them; the rows that need the CNN are scored again at
    the end."""
    calls = []

    def stop(*args, **kwargs):
        raise StopAtTheThesisCNN

    monkeypatch.setattr(reproduce, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(reproduce, "fit_keypoints", lambda s, f: calls.append(("fit", s.out.name)))
    monkeypatch.setattr(
        reproduce, "classical", lambda s, data, name, **k: calls.append(name) or tmp_path / name
    )
    monkeypatch.setattr(
        reproduce, "score_keypoints",
        lambda s, f, cnn=None, seq=None, sgbm=(None, None), finish=None: calls.append(
            ("score", s.out.relative_to(tmp_path / "out").as_posix(), cnn, seq, *sgbm, finish)
        ),
    )  # fmt: skip
    monkeypatch.setattr(reproduce, "fit", stop)
    s = settings(tmp_path)
    s.keypoints = True
    with pytest.raises(StopAtTheThesisCNN):
        reproduce.reproduce(s)
    sequences = tmp_path / s.scale.sequences_config
    assert calls == [
        ("fit", "keypoints"),
        "classical-pairs",
        "classical-sequences",
        ("score", "keypoints", None, sequences, tmp_path / "classical-pairs",
         tmp_path / "classical-sequences", None),
        # The same network finishing on the 640 renders of the pairs and the sequences.
        ("score", "keypoints/finish640x360", None, sequences, None, None, "640x360"),
    ]  # fmt: skip


def test_the_key_points_records_are_merged_as_soon_as_they_are_scored(tmp_path, monkeypatch):
    """A long reproduction stopped after its key points keeps their records (benchmarks.json),
    each naming the rig; the run's end merges them again with the rest."""
    import json

    monkeypatch.setattr(reproduce, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(reproduce, "fit_keypoints", lambda s, f: None)
    monkeypatch.setattr(reproduce, "classical", lambda s, data, name, **k: tmp_path / name)
    monkeypatch.setattr(
        reproduce, "score_keypoints",
        lambda s, f, cnn=None, seq=None, sgbm=(None, None), finish=None: {
            "rig_hfov_deg": 70.0, "finish_size": [640, 360] if finish else None,
            "part": "finish" if finish else "pairs"},
    )  # fmt: skip
    monkeypatch.setattr(
        reproduce, "keypoint_records",
        lambda result, command, prefix="reproduce": [
            {"name": f"{prefix}_{result['part']}", "value": 1.0, "unit": "m", "command": command,
             "date": "2026-12-25T00:00:00+00:00", "machine": "test"}],
    )  # fmt: skip
    monkeypatch.setattr(reproduce, "fit", lambda *a, **k: (_ for _ in ()).throw(StopAtTheThesisCNN))
    s = settings(tmp_path)
    s.keypoints, s.bench_out = True, tmp_path / "benchmarks.json"
    with pytest.raises(StopAtTheThesisCNN):
        reproduce.reproduce(s)
    found = {r["name"]: r for r in json.loads(s.bench_out.read_text())}
    assert set(found) == {"reproduce_pairs", "reproduce_finish640x360_finish"}
    assert all(r["rig_hfov_deg"] == 70.0 and "KEYPOINTS=1" in r["command"] for r in found.values())


class StopAtTheEvaluation(Exception):
    pass


def test_the_thesis_models_see_the_thesis_renders_and_the_key_points_the_native_ones(
    tmp_path, monkeypatch
):
    """The medium scale's CNNs, CNN-LSTM, curve and SGBM + ICP beside them train and score on
    its 640 × 360 renders scaled down; the estimator beyond the thesis on the native ones."""
    from dataclasses import replace

    fits, sensed = [], []
    monkeypatch.setattr(reproduce, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(
        reproduce, "fit", lambda s, name, recipe, data, *a: fits.append((name, data.name))
        or tmp_path / "runs" / name
    )  # fmt: skip
    predicted = {}

    def predict(s, name, run, *args):
        predicted[name] = args
        return tmp_path / name

    monkeypatch.setattr(reproduce, "predict", predict)
    monkeypatch.setattr(reproduce, "best_checkpoint", lambda run: run / "best.ckpt")
    monkeypatch.setattr(reproduce, "run_summary", lambda run: {"best_val_rmse_m": 1.0})
    monkeypatch.setattr(reproduce, "last_frame_args", lambda data, *a, **k: [data.name])
    monkeypatch.setattr(
        reproduce, "classical", lambda s, data, name, **k: sensed.append((data.name, name))
        or tmp_path / name
    )  # fmt: skip

    def stop(*args, **kwargs):
        raise StopAtTheEvaluation

    monkeypatch.setattr(reproduce, "evaluate", stop)
    medium = runs.SCALES["medium"]
    s = settings(tmp_path)
    s.scale = replace(s.scale, thesis_pairs_config=medium.thesis_pairs_config,
                      thesis_sequences_config=medium.thesis_sequences_config)  # fmt: skip
    with pytest.raises(StopAtTheEvaluation):
        reproduce.reproduce(s)
    by_name = dict(fits)
    assert by_name["yolo-thesis"] == by_name["yolo-mirror"] == "cnn-12-20-bg-rot-boom-medium-640"
    assert by_name["cnn-lstm"] == "rnn-12-20-medium-640"
    assert predicted["cnn-last-frame"][0][0] == "rnn-12-20-medium-640"  # its last frames
    assert all(data.endswith("-640") for name, data in fits if "train0" in name)
    assert sensed == [
        ("cnn-12-20-bg-rot-boom-medium-640", "classical-cnn-12-20-bg-rot-boom-medium-640"),
        ("rnn-12-20-medium-640", "classical-rnn-12-20-medium-640"),
    ]
    assert reproduce.classical_name(tmp_path / "a", tmp_path / "a", "pairs") == "classical-pairs"


def test_the_report_says_where_the_thesis_models_saw_scaled_down_renders():
    def result(pairs, sequences):
        return {"pairs": {"dataset": pairs}, "sequences": {"dataset": sequences}}

    scaled = reproduce_report._scaled_down(result("cnn-medium-640", "rnn-medium-640"))
    assert scaled == ", rendered at 640×360 and scaled down"
    assert reproduce_report._scaled_down(result("cnn-medium", "rnn-medium")) == ""
