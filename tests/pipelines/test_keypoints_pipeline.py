"""make keypoints's report and records: intervals beside every figure, the hybrid's paths."""

import os
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.pipelines import keypoint_report, keypoint_runs, keypoints
from stereo_lightning.pipelines.keypoint_report import benchmark_records
from stereo_lightning.pipelines.keypoint_runs import (
    HYBRID_LABEL,
    KEYPOINT_LABEL,
    LAST_FRAME,
    path_counts,
    summary,
)
from stereo_lightning.pipelines.keypoints import main, write_report
from tests.helpers import REPO


def _model(tmp_path, name: str, error_m: float, paths=None, flags=None) -> tuple[dict, object]:
    ids, true = np.arange(40), np.zeros((40, 3))
    offsets = np.random.default_rng(len(name)).normal(0, error_m, (40, 3))
    if flags is not None:
        offsets[np.asarray(flags, dtype=bool)] = 3.0  # the flagged pairs are the lost ones
    extra = {} if paths is None else {"path": np.array(paths)}
    extra |= {} if flags is None else {"low_confidence": np.asarray(flags, dtype=float)}
    path = tmp_path / f"{name}.parquet"
    pq.write_table(predictions_table(ids, true + offsets, true, "test", extra=extra), path)
    distance = np.linalg.norm(offsets, axis=1)
    entry = {"overall": {"count": 40, "rmse_m": float(np.sqrt(np.mean(distance**2))),
                         "median_m": float(np.median(distance)), "p95_m": 1.0,
                         "rmse_x_m": 0.1, "rmse_y_m": 0.1, "rmse_z_m": 0.1},
             "attitude": {"rotation_rmse_deg": 1.5}}  # fmt: skip
    return summary(entry, path), path


def test_the_report_and_records_carry_intervals_and_the_hybrids_paths(tmp_path):
    paths = ["classical"] * 30 + ["classical-from-learned"] * 6 + ["learned"] * 4
    keypoint, _ = _model(tmp_path, "kp", 0.3, flags=[1] * 5 + [0] * 35)
    assert keypoint["beyond_2m"] == 5 and keypoint["self_flags"]["beyond_2m_unflagged"] == 0
    mixed, mixed_path = _model(tmp_path, "hybrid", 0.2, paths)
    assert path_counts(mixed_path) == {
        "classical": 30,
        "classical-from-learned": 6,
        "learned": 4,
        "learned-over-icp": 0,
        "sparse-from-learned": 0,  # the opt-in sparse rule: off
    }
    result = {"fraction": 0.25, "data": "pairs", "fit": {"best_epoch": 9, "precision": "32-true"},
              "models": {KEYPOINT_LABEL: keypoint, HYBRID_LABEL: mixed},
              "hybrid_paths": {HYBRID_LABEL: path_counts(mixed_path)}}  # fmt: skip
    text = write_report(tmp_path / "report", result).read_text()
    assert (
        f"{HYBRID_LABEL}: classical 30, classical-from-learned 6, learned 4" in text
        and "1.50°" in text
        and "best epoch 9" in text
    )
    flags = keypoint["self_flags"]
    assert f"| {KEYPOINT_LABEL} | 5 | 0 | {100 * flags['kept_rmse_m']:.1f} |" in text
    assert "self_flags" not in mixed  # a file without the column has no such row
    records = {r["name"]: r for r in benchmark_records(result)}
    low = records["keypoints_train0_25_hybrid_test_rmse_low_m"]["value"]
    high = records["keypoints_train0_25_hybrid_test_rmse_high_m"]["value"]
    assert low <= records["keypoints_train0_25_hybrid_test_rmse_m"]["value"] <= high
    assert records["keypoints_train0_25_keypoint_rotation_error_deg"]["value"] == 1.5
    # Trained on the whole train split, the figures are the reproduction's.
    whole = {r["name"] for r in benchmark_records({**result, "fraction": 1.0})}
    assert {"reproduce_keypoint_test_rmse_m", "reproduce_hybrid_test_median_m",
            "reproduce_keypoint_rotation_error_deg"} <= whole  # fmt: skip


def test_a_fraction_outside_the_unit_interval_is_refused():
    with pytest.raises(SystemExit) as stop:
        main(["--train-fraction", "1.5"])
    assert stop.value.code == 2


def test_the_last_frames_get_their_table_and_make_reproduce_a_section_of_its_own(tmp_path):
    from stereo_lightning.pipelines.reproduce_report import _keypoints_section

    paths = ["classical-from-learned"] * 36 + ["learned"] * 4
    keypoint, _ = _model(tmp_path, "kp", 0.3)
    mixed, mixed_path = _model(tmp_path, "hybrid", 0.2, paths)
    last, _ = _model(tmp_path, "kp-last", 0.4)
    result = {"fraction": 1.0, "data": "pairs",
              "fit": {"best_epoch": 24, "best_val_rmse_m": 0.317, "precision": "32-true"},
              "models": {KEYPOINT_LABEL: keypoint, HYBRID_LABEL: mixed},
              "hybrid_paths": {HYBRID_LABEL: path_counts(mixed_path)},
              "sequences": {"data": "seqs", "models": {KEYPOINT_LABEL + LAST_FRAME: last},
                            "hybrid_paths": {}}}  # fmt: skip
    section = _keypoints_section({"keypoints": result})
    assert section.startswith("\n## Beyond the thesis") and "best epoch\n24" in section
    assert "validation RMSE 31.7 cm" in section
    assert f"| {KEYPOINT_LABEL}{LAST_FRAME} | 40 |" in section and "`seqs`" in section
    assert _keypoints_section({}) == ""  # without KEYPOINTS=1 the report has no such section
    records = {r["name"]: r for r in benchmark_records(result, "make reproduce KEYPOINTS=1")}
    assert records["reproduce_hybrid_test_rmse_m"]["command"] == "make reproduce KEYPOINTS=1"


def test_a_set_of_several_families_is_scored_per_family_and_named_apart(tmp_path):
    import pyarrow as pa

    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.pipelines.keypoint_runs import per_family
    from stereo_lightning.pipelines.keypoints import settings
    from stereo_lightning.testing import write_fake_dataset, write_manifest

    data = write_fake_dataset(tmp_path / "mixed", name="mixed", splits={"train": 4, "test": 6})
    table = read_manifest(data)
    names = ["a10", "fighter", "transport"] * (table.num_rows // 3 + 1)
    index = table.schema.get_field_index("receiver_family")
    families = pa.array(names[: table.num_rows], pa.string())
    write_manifest(data, table.set_column(index, "receiver_family", families))
    rows = [r for r in read_manifest(data).to_pylist() if r["split"] == "test"]
    true = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    off = np.array([[0.1 if r["receiver_family"] == "fighter" else 0.0, 0, 0] for r in rows])
    path = tmp_path / "kp.parquet"
    pq.write_table(
        predictions_table([r["sample_id"] for r in rows], true + off, true, "test"), path
    )
    found = per_family(data, [(KEYPOINT_LABEL, path)])[KEYPOINT_LABEL]
    assert found["fighter"]["rmse_m"] == pytest.approx(0.1) and found["a10"]["rmse_m"] == 0.0
    assert sum(row["count"] for row in found.values()) == len(rows)
    s = settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1, families=True)
    assert s.scale.pairs_config.endswith("-families")
    assert s.scale.keypoint_recipe.endswith("-families")
    row = {"rmse_m": 0.1, "median_m": 0.1, "rmse_interval_m": [0.1, 0.1],
           "median_interval_m": [0.1, 0.1], "rotation_rmse_deg": None}  # fmt: skip
    result = {"fraction": 0.25, "data": "x-families", "fit": {"precision": "32-true"},
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    names = {r["name"] for r in benchmark_records(result)}
    assert "keypoints_families_train0_25_keypoint_test_rmse_m" in names


def test_a_randomised_fit_has_its_own_records_and_says_so_in_its_report(tmp_path):
    from stereo_lightning.pipelines.keypoints import training_images_note

    row = {"rmse_m": 0.2, "median_m": 0.1, "rmse_interval_m": [0.1, 0.3],
           "median_interval_m": [0.1, 0.1], "rotation_rmse_deg": 1.0}  # fmt: skip
    config = "configs/degrade/randomise-photometric.yaml"
    result = {"fraction": 0.25, "data": "x", "fit": {"precision": "32-true"},
              "train_degradations": config,
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    records = {r["name"]: r for r in benchmark_records(result)}
    found = records["keypoints_randomised_train0_25_keypoint_test_rmse_m"]
    assert found["value"] == 0.2 and f"--train-degradations {config}" in found["command"]
    assert not any(name.startswith("keypoints_train") for name in records)
    assert config in training_images_note(result)
    assert training_images_note({**result, "train_degradations": None}) == ""


def test_the_640_input_trains_at_that_size_on_the_640_render_with_records_of_its_own(
    tmp_path, monkeypatch
):  # fmt: skip
    from stereo_lightning.pipelines.steps import REPO

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1, input_size="640x360")
    assert s.scale.pairs_config == "cnn-12-20-bg-rot-boom-medium-640"
    assert (REPO / "configs" / "render" / f"{s.scale.pairs_config}.yaml").is_file()

    class Fitted(Exception):
        pass

    def fake_fit(s, name, recipe, data, epochs, extra):
        raise Fitted(extra)

    monkeypatch.setattr(keypoint_runs, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(keypoint_runs, "fit", fake_fit)
    with pytest.raises(Fitted) as fitted:
        keypoint_runs.run(s, 0.25, input_size="640x360")
    extra = fitted.value.args[0]
    assert extra[extra.index("--model.init_args.input_size") + 1] == "[640, 360]"

    row, _ = _model(tmp_path, "kp", 0.2)
    result = {
        "fraction": 0.25,
        "data": "x-640",
        "fit": {"precision": "bf16-mixed", "best_epoch": 30},
        "hybrid_paths": {},
        "input_size": [640, 360],
        "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row},
    }
    records = {r["name"]: r for r in benchmark_records(result)}
    found = records["keypoints_input640x360_train0_25_keypoint_test_rmse_m"]
    assert "--input 640x360" in found["command"]
    assert "seeing each image at 640 × 360" in write_report(tmp_path / "r", result).read_text()
    assert not any(name.startswith("keypoints_train0_25") for name in records)


def test_the_640_finish_reuses_the_fit_and_scores_sgbm_and_the_hybrid_on_the_640_render(
    tmp_path, monkeypatch
):  # fmt: skip

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    seen = {}

    class Finished(Exception):
        pass

    def fake_hybrid(s, data, start_from, name, **kwargs):
        seen["hybrid"] = (data.name, start_from.name)
        raise Finished

    monkeypatch.setattr(keypoint_runs, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(keypoint_runs, "fit", lambda *args: tmp_path / "runs" / "kp" / "run")
    monkeypatch.setattr(
        keypoint_runs, "predict", lambda s, name, run_dir, extra: tmp_path / "kp.pq"
    )
    monkeypatch.setattr(
        keypoint_runs, "classical", lambda s, data, name: seen.setdefault("sgbm", data.name)
    )
    monkeypatch.setattr(keypoint_runs, "hybrid", fake_hybrid)
    with pytest.raises(Finished):
        keypoint_runs.run(s, 0.25, finish="640x360")
    # The network's own (320 × 180) estimates start ICP on the 640 × 360 render of its poses.
    assert seen == {"sgbm": "cnn-12-20-bg-rot-boom-medium-640-scored",
                    "hybrid": ("cnn-12-20-bg-rot-boom-medium-640-scored", "kp.pq")}  # fmt: skip

    row, _ = _model(tmp_path, "kp", 0.2)
    result = {"fraction": 0.25, "data": "x", "scored_on": "x-640", "finish_size": [640, 360],
              "fit": {"precision": "bf16-mixed", "best_epoch": 30}, "hybrid_paths": {},
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    records = {r["name"]: r for r in benchmark_records(result)}
    found = records["keypoints_finish640x360_train0_25_hybrid_test_rmse_m"]
    assert "--finish 640x360" in found["command"]
    assert (
        "`x-640`, the same poses rendered at 640 × 360"
        in write_report(tmp_path / "r", result).read_text()
    )


def test_a_finish_of_the_inputs_own_size_is_refused(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["--finish", "320x180"])
    assert exited.value.code == 2 and "--finish 320x180" in capsys.readouterr().err


def test_the_families_set_finishes_on_its_own_640_render(tmp_path, monkeypatch):

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1, families=True)
    rendered = []

    class Finished(Exception):
        pass

    def fake_render(s, config, count):
        rendered.append(config)
        if config.endswith("-640-scored"):
            raise Finished
        return tmp_path / config

    monkeypatch.setattr(keypoint_runs, "render", fake_render)
    monkeypatch.setattr(keypoint_runs, "fit", lambda *args: tmp_path / "runs" / "kp" / "run")
    monkeypatch.setattr(
        keypoint_runs, "predict", lambda s, name, run_dir, extra: tmp_path / "kp.pq"
    )
    with pytest.raises(Finished):
        keypoint_runs.run(s, 1.0, finish="640x360")
    assert rendered == ["cnn-12-20-bg-rot-boom-medium-families",
                        "cnn-12-20-bg-rot-boom-medium-families-640-scored"]  # fmt: skip


def test_the_pairs_are_averaged_with_the_key_points_after_the_bias_step(tmp_path, monkeypatch):
    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    seen = {}

    class Finished(Exception):
        pass

    def fake_fused(s, hybrid_frames, keypoint_frames):
        seen["fused"] = (hybrid_frames.name, keypoint_frames.name)
        return tmp_path / "averaged.pq"

    def fake_scored(s, data, entries):
        seen["entries"] = dict(entries)
        raise Finished

    monkeypatch.setattr(keypoint_runs, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(keypoint_runs, "fit", lambda *args: tmp_path / "runs" / "kp" / "run")
    monkeypatch.setattr(
        keypoint_runs, "predict", lambda s, name, run_dir, extra: tmp_path / "kp.pq"
    )
    monkeypatch.setattr(keypoint_runs, "classical", lambda s, data, name: tmp_path / "sgbm.pq")
    monkeypatch.setattr(
        keypoint_runs, "hybrid", lambda s, data, start, name, **kw: tmp_path / "h.pq"
    )
    monkeypatch.setattr(keypoint_runs, "debias", lambda s, p, data: tmp_path / "h-debiased.pq")
    monkeypatch.setattr(keypoint_runs, "fused", fake_fused)
    monkeypatch.setattr(keypoint_runs, "path_counts", lambda path: {})
    monkeypatch.setattr(keypoint_runs, "rig_hfov_deg", lambda card: 70.0)
    monkeypatch.setattr(keypoint_runs, "run_summary", lambda run_dir: {})
    monkeypatch.setattr(keypoint_runs, "Dataset", lambda root: type("Set", (), {"card": dict})())
    monkeypatch.setattr(keypoint_runs, "scored", fake_scored)
    with pytest.raises(Finished):
        keypoint_runs.run(s, 0.25, finish="640x360")
    assert seen["fused"] == ("h-debiased.pq", "kp.pq")
    assert seen["entries"][keypoint_runs.FUSED_LABEL] == tmp_path / "averaged.pq"


def test_the_average_is_made_again_only_when_an_input_is_newer(tmp_path, monkeypatch):
    import os
    from pathlib import Path

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    steps = []

    def fake_step(s, title, args, log):
        steps.append(args)
        Path(args[args.index("--out") + 1]).write_text("made")

    monkeypatch.setattr(keypoint_runs, "step", fake_step)
    hybrid, points = tmp_path / "h.parquet", tmp_path / "kp.parquet"
    hybrid.write_text("h"), points.write_text("k")
    out = keypoint_runs.fused(s, hybrid, points)
    assert out == tmp_path / "h-fused.parquet" and len(steps) == 1
    assert steps[0][steps[0].index("--fit-split") + 1] == "val"
    keypoint_runs.fused(s, hybrid, points)
    assert len(steps) == 1  # current: not made again
    later = out.stat().st_mtime_ns + 10**9
    os.utime(points, ns=(later, later))
    keypoint_runs.fused(s, hybrid, points)
    assert len(steps) == 2


def test_every_pair_set_a_finish_scores_has_its_validation_and_test_render():
    from stereo_lightning.studio.config import load_config

    for base in [
        *keypoint_runs.RANGES.values(),
        keypoint_runs.RANGES["12-20"] + keypoint_runs.FAMILIES,
    ]:
        for size, suffix in keypoint_runs.FINISH_RENDERS.items():
            if not suffix:
                continue
            config = load_config(REPO / "configs/render" / f"{base}{suffix}.yaml")
            plain = load_config(REPO / "configs/render" / f"{base}.yaml")
            assert config.render.kept_splits() == ("val", "test")
            assert list(config.camera.resolution) == list(keypoint_runs.INPUT_SIZES[size])
            assert (config.seed, config.count, config.splits) == (plain.seed, plain.count,
                                                                  plain.splits)  # fmt: skip


def test_every_sequence_set_a_finish_scores_has_its_validation_and_test_render():
    from stereo_lightning.studio.config import load_config

    for base in keypoints.RANGE_SEQUENCES.values():
        config = load_config(REPO / "configs/render" / f"{base}-640-scored.yaml")
        plain = load_config(REPO / "configs/render" / f"{base}.yaml")
        assert config.render.kept_splits() == ("val", "test")
        assert list(config.camera.resolution) == [640, 360]
        assert (config.seed, config.count, config.splits, config.kind) == (
            plain.seed, plain.count, plain.splits, plain.kind)  # fmt: skip


def test_an_input_size_that_is_not_offered_is_refused(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["--input", "1280x720"])
    assert exited.value.code == 2 and "invalid choice: '1280x720'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["--input", "640x360", "--families"])
    assert exited.value.code == 2 and "no three-family render" in capsys.readouterr().err


def test_cycles_in_training_renders_the_fits_pairs_and_passes_them_as_the_alternate(
    tmp_path, monkeypatch
):  # fmt: skip
    from stereo_lightning.errors import InputError
    from stereo_lightning.studio.config import load_config
    from stereo_lightning.studio.plan import split_counts

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    rendered = []

    class Fitted(Exception):
        pass

    def fake_render(s, config, count):
        rendered.append(config)
        return tmp_path / config

    def fake_fit(s, name, recipe, data, epochs, extra):
        raise Fitted(data, extra)

    monkeypatch.setattr(keypoint_runs, "render", fake_render)
    monkeypatch.setattr(keypoint_runs, "fit", fake_fit)
    with pytest.raises(Fitted) as fitted:
        keypoint_runs.run(s, 0.25, train_alternate="cycles")
    data, extra = fitted.value.args
    assert data == tmp_path / "cnn-12-20-bg-rot-boom-medium"  # trained on the main render
    other = "cnn-12-20-bg-rot-boom-medium-cycles-train0.25"
    assert rendered == ["cnn-12-20-bg-rot-boom-medium", other]
    assert extra[extra.index("--data.init_args.train_alternate") + 1] == str(tmp_path / other)
    config = load_config(f"configs/render/{other}.yaml")
    main_config = load_config("configs/render/cnn-12-20-bg-rot-boom-medium.yaml")
    assert config.render.engine == "cycles" and (config.seed, config.count, config.splits) == (
        main_config.seed, main_config.count, main_config.splits)  # fmt: skip
    assert split_counts(config) == {"train": {"sequences": 813, "frames": 813}}
    with pytest.raises(InputError, match=r"no render config .*cycles-train0\.5\.yaml"):
        keypoint_runs.run(s, 0.5, train_alternate="cycles")

    row, _ = _model(tmp_path, "kp", 0.2)
    result = {"fraction": 0.25, "data": "x", "train_alternate": "cycles", "hybrid_paths": {},
              "fit": {"precision": "32-true", "best_epoch": 3},
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    names = {r["name"] for r in benchmark_records(result)}
    assert "keypoints_withcycles_train0_25_keypoint_test_rmse_m" in names
    assert "half the time from a cycles render" in write_report(tmp_path / "r", result).read_text()


def test_a_fit_with_cycles_and_photometric_draws_has_records_apart_from_each_alone(tmp_path):
    row, _ = _model(tmp_path, "kp", 0.2)
    base = {"fraction": 0.25, "data": "x", "fit": {"precision": "32-true"},
            "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    config = "configs/degrade/randomise-photometric.yaml"
    both = benchmark_records({**base, "train_alternate": "cycles", "train_degradations": config})
    alone = [benchmark_records({**base, "train_alternate": "cycles"}),
             benchmark_records({**base, "train_degradations": config})]  # fmt: skip
    names = {r["name"] for r in both}
    assert "keypoints_withcycles_randomised_train0_25_keypoint_test_rmse_m" in names
    assert not names & {r["name"] for records in alone for r in records}
    assert f"--train-alternate cycles --train-degradations {config}" in both[0]["command"]


def test_the_hybrid_gets_a_row_with_icps_bias_off_where_validation_can_fit_it(tmp_path):
    """keypoint_runs.debias: the bias step on the hybrid's file (val and test rows), its records
    beside the hybrid's; too few validation pairs and the row is left out, not failed."""

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    rng = np.random.default_rng(0)
    true = np.c_[rng.uniform(12, 20, 120), rng.uniform(-6, 6, 120), rng.uniform(-4, 6, 120)]
    predicted = true * 1.008 + 0.02 + rng.normal(0, 0.01, true.shape)
    splits = np.where(np.arange(120) % 2, "val", "test")
    paths = np.array(["classical-from-learned"] * 120)
    mixed = tmp_path / "hybrid.parquet"
    pq.write_table(predictions_table(np.arange(120), predicted, true, splits,
                                     extra={"path": paths}), mixed)  # fmt: skip
    debiased = keypoint_runs.debias(s, mixed)
    assert debiased == tmp_path / "hybrid-debiased.parquet" and debiased.is_file()
    assert debiased.with_suffix(".bias.json").is_file()
    corrected = pq.read_table(debiased).column("x_pred").to_numpy()
    test = splits == "test"
    assert (
        np.abs(corrected - true[:, 0])[test].mean() < 0.3 * np.abs(predicted - true)[test, 0].mean()
    )

    made = debiased.stat().st_mtime_ns
    assert keypoint_runs.debias(s, mixed) == debiased and debiased.stat().st_mtime_ns == made
    os.utime(mixed, ns=(made + 10**9, made + 10**9))  # the hybrid re-made since: made again
    keypoint_runs.debias(s, mixed)
    assert debiased.stat().st_mtime_ns > made
    ratios = keypoint_runs.paired_ratios(debiased, mixed)
    assert ratios["rmse"][1] <= ratios["rmse"][0] <= ratios["rmse"][2] < 1.0
    assert ratios["median"][0] < 0.5  # the bias was most of the error here
    row, _ = _model(tmp_path, "kp", 0.2)
    text = keypoint_report.format_tables({"models": {HYBRID_LABEL: row}, "hybrid_paths": {},
                                    "bias_off_ratio": ratios})  # fmt: skip
    assert f"RMSE × {ratios['rmse'][0]:.2f} [{ratios['rmse'][1]:.2f}" in "\n".join(text)

    few = tmp_path / "few.parquet"
    pq.write_table(predictions_table(np.arange(40), predicted[:40], true[:40], splits[:40],
                                     extra={"path": paths[:40]}), few)  # fmt: skip
    assert keypoint_runs.debias(s, few) is None and not (tmp_path / "few-debiased.parquet").exists()

    row, _ = _model(tmp_path, "kp", 0.2)
    result = {"fraction": 1.0, "data": "x", "fit": {"precision": "bf16-mixed"},
              "hybrid_paths": {}, "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row,
                                             keypoint_runs.DEBIASED_LABEL: row}}  # fmt: skip
    names = {r["name"] for r in benchmark_records(result)}
    assert {"reproduce_hybrid_debiased_test_rmse_m", "reproduce_hybrid_test_rmse_m"} <= names


def test_a_set_of_several_families_gets_one_bias_fit_per_family(tmp_path, monkeypatch):

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    rng = np.random.default_rng(1)
    true = np.c_[rng.uniform(20, 28, 240), rng.uniform(-6, 6, 240), rng.uniform(-4, 6, 240)]
    splits = np.where(np.arange(240) % 2, "val", "test")
    mixed = tmp_path / "hybrid.parquet"
    paths = {"path": np.array(["classical"] * 240)}
    pq.write_table(predictions_table(np.arange(240), true + 0.02, true, splits, extra=paths), mixed)
    families = np.where(np.arange(240) % 4 < 2, "a10", "fighter").astype(object)
    card = {"config": {"scene": {"receiver": {"families": ["a10", "fighter"]}}}}
    monkeypatch.setattr(keypoint_runs, "Dataset", lambda data: SimpleNamespace(card=lambda: card))
    monkeypatch.setattr(keypoint_runs, "family_of_rows", lambda table, data: families)
    asked = []
    monkeypatch.setattr(keypoint_runs, "step", lambda s, name, args, log: asked.append(args))
    keypoint_runs.debias(s, mixed, tmp_path / "families-set")
    (args,) = asked
    assert args[args.index("--by-family") + 1] == str(tmp_path / "families-set")
    # 60 validation pairs a family are needed (two folds of 30): with 30 the row is left out.
    families[:120] = "transport"
    assert keypoint_runs.debias(s, mixed, tmp_path / "families-set") is None and len(asked) == 1


def test_the_hybrid_runs_again_when_its_start_is_newer(tmp_path, monkeypatch):
    """A start file predicted again (a newer key-point geometry) makes its hybrid stale; an
    older one reuses it."""

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    runs = []

    def fake_step(s, label, args, log):
        runs.append(label)
        out = args[args.index("--out") + 1]
        with open(out, "w") as handle:
            handle.write("rows")

    monkeypatch.setattr(keypoint_runs, "step", fake_step)
    start = tmp_path / "kp.parquet"
    start.write_text("start")
    (s.out / "predictions").mkdir(parents=True)
    made = keypoint_runs.hybrid(s, tmp_path, start, "hybrid-kp")
    assert made.is_file() and len(runs) == 1
    keypoint_runs.hybrid(s, tmp_path, start, "hybrid-kp")
    assert len(runs) == 1
    later = made.stat().st_mtime_ns + 10**9
    os.utime(start, ns=(later, later))
    keypoint_runs.hybrid(s, tmp_path, start, "hybrid-kp")
    assert len(runs) == 2


def test_the_sequences_are_scored_on_each_last_frame_and_tracked_over_every_frame(
    tmp_path, monkeypatch
):  # fmt: skip
    from stereo_lightning.pipelines.keypoint_runs import TRACKED

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    predicted, hybrids, tracked, scored = [], [], [], {}

    def fake_predict(s, name, run_dir, extra):
        predicted.append((name, extra[extra.index("--data.init_args.last_frame_only") + 1]))
        return tmp_path / f"{name}.parquet"

    def fake_hybrid(s, data, start_from, name, **kwargs):
        hybrids.append((start_from.stem, kwargs.get("last_frames", False)))
        return tmp_path / f"{name}.parquet"

    monkeypatch.setattr(keypoint_runs, "predict", fake_predict)
    monkeypatch.setattr(keypoint_runs, "hybrid", fake_hybrid)
    monkeypatch.setattr("stereo_lightning.pipelines.runs.dataset_name", lambda d: "seqs")
    monkeypatch.setattr(
        keypoint_runs,
        "tracked",
        lambda s, data, per_frame: tracked.append(per_frame.stem) or per_frame,
    )
    monkeypatch.setattr(
        keypoint_runs, "scored", lambda s, data, entries: scored.update(entries) or {"models": {}}
    )
    monkeypatch.setattr(keypoint_runs, "path_counts", lambda path: {})
    fused = []

    def fake_fused(s, hybrid_frames, keypoint_frames):
        fused.append((hybrid_frames.stem, keypoint_frames.stem))
        return hybrid_frames.with_name(f"{hybrid_frames.stem}-fused.parquet")

    monkeypatch.setattr(keypoint_runs, "fused", fake_fused)
    keypoint_runs.last_frames(s, "kp", tmp_path / "run", tmp_path / "seqs", tmp_path / "sgbm.pq")
    assert predicted == [("kp-last-frame", "true"), ("kp-every-frame", "false")]
    assert hybrids == [("kp-last-frame", True), ("kp-every-frame", False)]
    assert tracked == ["kp-every-frame", "hybrid-kp-every-frame", "hybrid-kp-every-frame-fused"]
    assert fused == [("hybrid-kp-every-frame", "kp-every-frame")]
    assert {KEYPOINT_LABEL + TRACKED, HYBRID_LABEL + TRACKED,
            keypoint_runs.FUSED_LABEL + TRACKED} <= set(scored)  # fmt: skip

    # With a finish, SGBM + ICP run on the sequences' render at that size (the network on its
    # own), and the hybrid is tracked with ICP's bias off as well.
    hybrids.clear(), tracked.clear(), scored.clear(), fused.clear()
    finished_on = []
    monkeypatch.setattr(keypoint_runs, "render", lambda s, config, count: tmp_path / config)
    monkeypatch.setattr(keypoint_runs, "hybrid", lambda s, data, start_from, name, **kw:
                        finished_on.append(data.name) or tmp_path / f"{name}.parquet")  # fmt: skip
    monkeypatch.setattr(keypoint_runs, "classical", lambda s, data, name, **kw:
                        finished_on.append(data.name) or tmp_path / "sgbm640.pq")  # fmt: skip
    monkeypatch.setattr(keypoint_runs, "debias", lambda s, predictions, data:
                        predictions.with_name(f"{predictions.stem}-debiased.parquet"))  # fmt: skip
    keypoint_runs.last_frames(s, "kp", tmp_path / "run", tmp_path / "seqs", None, "640x360",
                              debias_frames=True)  # fmt: skip
    assert finished_on == ["seqs-640-scored"] * 3
    assert tracked == ["kp-every-frame", "hybrid-kp-every-frame-640x360",
                       "hybrid-kp-every-frame-640x360-debiased",
                       "hybrid-kp-every-frame-640x360-debiased-fused"]  # fmt: skip
    assert keypoint_runs.DEBIASED_LABEL + TRACKED in scored
    assert fused == [("hybrid-kp-every-frame-640x360-debiased", "kp-every-frame")]  # bias off

    # A network that sees 640 × 360 frames itself: its hybrid on those same frames, tracked
    # with ICP's bias off too.
    hybrids.clear(), tracked.clear(), scored.clear(), fused.clear(), finished_on.clear()
    keypoint_runs.last_frames(s, "kp", tmp_path / "run", tmp_path / "seqs-640-scored", None,
                              debias_frames=True)  # fmt: skip
    assert finished_on == ["seqs-640-scored"] * 3
    assert tracked == [
        "kp-every-frame",
        "hybrid-kp-every-frame",
        "hybrid-kp-every-frame-debiased",
        "hybrid-kp-every-frame-debiased-fused",
    ]


def test_the_12_50_range_trains_on_its_own_set_with_records_of_its_own(tmp_path):

    s = keypoints.settings(tmp_path / "o", tmp_path / "r", tmp_path, 1, range_m="12-50")
    assert s.scale.pairs_config == "cnn-12-50-medium"
    assert keypoint_runs.range_of("cnn-12-50-medium-640") == "12-50"
    assert keypoint_runs.range_of("cnn-12-20-bg-rot-boom-medium-families") == "12-20"
    row, _ = _model(tmp_path, "kp", 0.2)
    result = {"fraction": 1.0, "data": "cnn-12-50-medium", "range": "12-50",
              "rig_hfov_deg": 70.0, "fit": {"precision": "bf16-mixed"}, "hybrid_paths": {},
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    records = {r["name"]: r for r in benchmark_records(result)}
    found = records["keypoints_12_50_train1_hybrid_test_median_m"]
    assert "--range 12-50" in found["command"] and found["rig_hfov_deg"] == 70.0


def _approach_model(tmp_path, name: str, fraction_of_range: float, sigma_scale=1.0):
    """A 12-50 m file whose errors are ``fraction_of_range`` of each pair's range, with σ."""
    ids = np.arange(60)
    true = np.zeros((60, 3))
    true[:, 0] = np.linspace(12.0, 50.0, 60)
    offsets = np.zeros((60, 3))
    offsets[:, 1] = fraction_of_range * true[:, 0]
    sigma = np.abs(offsets) + 0.01
    path = tmp_path / f"{name}.parquet"
    extra = {f"sigma_{a}_m": sigma_scale * sigma[:, k] for k, a in enumerate("xyz")}
    pq.write_table(predictions_table(ids, true + offsets, true, "test", extra=extra), path)
    distance = np.abs(offsets[:, 1])
    entry = {"overall": {"count": 60, "rmse_m": float(np.sqrt(np.mean(distance**2))),
                         "median_m": float(np.median(distance)), "p95_m": 1.0,
                         "rmse_x_m": 0.0, "rmse_y_m": 0.1, "rmse_z_m": 0.0},
             "calibration": {
                 "raw": {"coverage_1sigma": 0.5, "coverage_2sigma": 0.8},
                 "calibrated": {"coverage_1sigma": 0.69, "coverage_2sigma": 0.95}}}  # fmt: skip
    return summary(entry, path)


def test_the_approach_is_scored_per_band_and_recorded_under_the_issues_names(tmp_path):
    keypoint = _approach_model(tmp_path, "kp", 0.005)
    assert [b["band"] for b in keypoint["bands"]] == ["12-20", "20-30", "30-50"]
    assert all(b["median_fraction_of_range"] == pytest.approx(0.005) for b in keypoint["bands"])
    assert sum(b["count"] for b in keypoint["bands"]) == 60
    assert keypoint["coverage"] == {"coverage_1sigma": 0.69, "coverage_2sigma": 0.95,
                                    "calibrated": True}  # fmt: skip
    hybrid = _approach_model(tmp_path, "hybrid", 0.002)
    tracked = _approach_model(tmp_path, "tracked", 0.001)
    result = {"fraction": 1.0, "data": "cnn-12-50-medium", "range": "12-50",
              "finish_size": [640, 360], "fit": {"precision": "bf16-mixed"},
              "models": {KEYPOINT_LABEL: keypoint, HYBRID_LABEL: hybrid},
              "sequences": {"models": {HYBRID_LABEL + keypoint_runs.TRACKED: tracked}}}  # fmt: skip
    # Where the finish fitted ICP's bias, the tracker's records are the bias-off hybrid's.
    debiased = _approach_model(tmp_path, "tracked-debiased", 0.0005)
    with_bias_off = {**result, "sequences": {"models": {
        HYBRID_LABEL + keypoint_runs.TRACKED: tracked,
        keypoint_runs.DEBIASED_LABEL + keypoint_runs.TRACKED: debiased}}}  # fmt: skip
    chosen = {r["name"]: r for r in benchmark_records(with_bias_off)}
    assert chosen["tracker_12_50_last_frame_rmse_m"]["value"] == debiased["rmse_m"]
    # Where each frame's hybrid and key points were averaged, the estimator answers with the
    # average: the tracker's records are its, the hybrid alone's under names of their own.
    averaged = _approach_model(tmp_path, "tracked-fused", 0.0002)
    with_bias_off["sequences"]["models"][keypoint_runs.FUSED_LABEL + keypoint_runs.TRACKED] = (
        averaged
    )
    chosen = {r["name"]: r for r in benchmark_records(with_bias_off)}
    assert chosen["tracker_12_50_last_frame_rmse_m"]["value"] == averaged["rmse_m"]
    assert "averaged per axis" in chosen["tracker_12_50_last_frame_median_m"]["estimator"]
    assert chosen["tracker_12_50_hybrid_last_frame_rmse_m"]["value"] == debiased["rmse_m"]
    assert "bias off" in chosen["tracker_12_50_hybrid_coverage_2sigma"]["estimator"]
    assert "averaged per axis" in chosen["tracker_coverage_1sigma"]["estimator"]
    records = {r["name"]: r for r in benchmark_records(result)}
    assert records["keypoints_12_50_hybrid_test_median_m"]["value"] == hybrid["median_m"]
    assert records["keypoints_12_50_hybrid_test_rmse_m"]["estimator"] == HYBRID_LABEL
    assert records["keypoints_12_50_keypoint_test_rmse_m"]["finish"] == "640x360"
    assert records["keypoints_12_50_keypoint_test_median_m"]["value"] == keypoint["median_m"]
    for stat in ("rmse", "median"):  # each with its interval, as the README's table reads it
        low, _ = keypoint[f"{stat}_interval_m"]
        assert records[f"keypoints_12_50_keypoint_test_{stat}_low_m"]["value"] == low
        assert (
            records[f"tracker_12_50_last_frame_{stat}_high_m"]["value"]
            == (tracked[f"{stat}_interval_m"][1])
        )
    band = records[
        "keypoints_12_50_finish640x360_train1_keypoint_band_30_50_median_fraction_of_range"
    ]
    assert band["value"] == pytest.approx(0.005)
    assert records["tracker_12_50_last_frame_rmse_m"]["value"] == tracked["rmse_m"]
    assert "--sequences" in records["tracker_12_50_last_frame_rmse_m"]["command"]
    assert records["tracker_coverage_2sigma"]["value"] == 0.95
    assert records["tracker_coverage_1sigma"]["range_m"] == "12-50"
    # A network that sees 640 × 360 itself: its records name the images SGBM matched.
    own = {**result, "finish_size": None, "input_size": [640, 360]}
    tracker = {r["name"]: r for r in benchmark_records(own)}["tracker_12_50_last_frame_rmse_m"]
    assert (tracker["finish"], tracker["input"]) == ("640x360", "640x360")
    # At 12-20 m (make reproduce's) the tracker is named by its range; no 12-50 names.
    result |= {"range": "12-20", "data": "cnn-12-20-bg-rot-boom-medium", "finish_size": None}
    names = {r["name"] for r in benchmark_records(result)}
    assert "tracker_12_20_last_frame_rmse_m" in names
    assert not any(n.startswith("keypoints_12_50") for n in names)


def test_the_report_has_the_band_table_and_the_trackers_coverage(tmp_path):
    keypoint = _approach_model(tmp_path, "kp", 0.005)
    tracked = _approach_model(tmp_path, "tracked", 0.001)
    result = {"fraction": 1.0, "data": "cnn-12-50-medium", "range": "12-50",
              "fit": {"precision": "bf16-mixed", "best_epoch": 20}, "hybrid_paths": {},
              "models": {KEYPOINT_LABEL: keypoint | {"rotation_rmse_deg": None}},
              "sequences": {"data": "rnn-12-50-medium", "hybrid_paths": {}, "models": {
                  HYBRID_LABEL + keypoint_runs.TRACKED: tracked | {"rotation_rmse_deg": None},
              }}}  # fmt: skip
    text = "\n".join(keypoint_report.format_tables(result))
    assert f"| {KEYPOINT_LABEL} | 30-50 | 32 |" in text and "0.50 % |" in text
    assert "tracked to the last frame 69 / 95 %" in text


def test_make_reproduces_tracker_records_are_the_finishs_where_it_tracked_the_sequences(tmp_path):
    from stereo_lightning.pipelines.reproduce import keypoint_part_records

    keypoint = _approach_model(tmp_path, "kp", 0.005)
    at_320 = _approach_model(tmp_path, "tracked320", 0.002)
    at_640 = _approach_model(tmp_path, "tracked640", 0.001)
    base = {"fraction": 1.0, "data": "cnn-12-20-bg-rot-boom-medium", "range": "12-20",
            "rig_hfov_deg": 70.0, "fit": {"precision": "bf16-mixed"},
            "models": {KEYPOINT_LABEL: keypoint, HYBRID_LABEL: keypoint}}  # fmt: skip
    tracked = keypoint_runs.DEBIASED_LABEL + keypoint_runs.TRACKED
    result = {
        "keypoints": {**base, "sequences": {"models": {HYBRID_LABEL + keypoint_runs.TRACKED:
                                                       at_320}}},
        "keypoints_finish": {**base, "finish_size": [640, 360],
                             "sequences": {"models": {tracked: at_640}}},
    }  # fmt: skip
    records = keypoint_part_records(result, "make reproduce")
    rmse = [r for r in records if r["name"] == "tracker_12_20_last_frame_rmse_m"]
    assert [r["value"] for r in rmse] == [at_640["rmse_m"]]
    assert rmse[0]["finish"] == "640x360"
    # Without the finish's sequences, the 320 × 180 tracker's stand.
    result["keypoints_finish"] = {**base, "finish_size": [640, 360]}
    rmse = [r for r in keypoint_part_records(result, "make reproduce")
            if r["name"] == "tracker_12_20_last_frame_rmse_m"]  # fmt: skip
    assert [r["value"] for r in rmse] == [at_320["rmse_m"]]


def test_the_sparse_rule_runs_the_pairs_hybrid_with_its_bound_and_has_records_apart(
    tmp_path, monkeypatch
):  # fmt: skip
    """--sparse-within-sigmas K: the pairs' hybrid is run with ``classical
    --sparse-within-sigmas K``, its file named for it; its records and report say so."""
    from stereo_lightning.pipelines.steps import HybridStart, classical_command

    args = classical_command(tmp_path / "d", tmp_path / "o.pq",
                             start=HybridStart(tmp_path / "kp.pq", 0.8, 3.0))  # fmt: skip
    assert args[args.index("--sparse-within-sigmas") + 1] == "3.0"
    assert "--sparse-within-sigmas" not in classical_command(
        tmp_path / "d", tmp_path / "o.pq", start=HybridStart(tmp_path / "kp.pq", 0.8)
    )

    s = keypoints.settings(tmp_path / "out", tmp_path / "runs", tmp_path, 1)
    commands = []
    monkeypatch.setattr(keypoint_runs, "trust_bound", lambda path: 0.8)
    monkeypatch.setattr(keypoint_runs, "step", lambda s, name, args, log: commands.append(args))
    start = tmp_path / "kp.parquet"
    start.write_bytes(b"")
    found = keypoint_runs.hybrid(s, tmp_path / "d", start, "hybrid-kp", trust_from=start,
                                 sparse_within_sigmas=3.0)  # fmt: skip
    assert found.name == "hybrid-kp-trust0.800-sparse3.parquet"
    assert "--sparse-within-sigmas" in commands[0]

    row, _ = _model(tmp_path, "kp", 0.2)
    result = {"fraction": 1.0, "data": "cnn-12-20-bg-rot-boom-medium-families",
              "finish_size": [640, 360], "scored_on": "x-640", "sparse_within_sigmas": 3.0,
              "hybrid_paths": {},
              "fit": {"precision": "bf16-mixed", "best_epoch": 30},
              "models": {KEYPOINT_LABEL: row, HYBRID_LABEL: row}}  # fmt: skip
    records = {r["name"]: r for r in benchmark_records(result)}
    found = records["keypoints_families_finish640x360_sparse3_train1_hybrid_test_rmse_m"]
    assert "--sparse-within-sigmas 3" in found["command"]
    assert "thin-cloud rule at K = 3" in write_report(tmp_path / "r", result).read_text()


def test_a_sparse_bound_that_is_not_positive_is_refused(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["--sparse-within-sigmas", "0"])
    assert exited.value.code == 2 and "--sparse-within-sigmas" in capsys.readouterr().err


def test_a_640_network_sees_the_sequences_render_at_its_own_size(capsys, monkeypatch):
    assert keypoints.sequence_config("12-50", "640x360") == "rnn-12-50-medium-640-scored"
    assert keypoints.sequence_config("12-20", "320x180") == "rnn-12-20-medium"
    for range_m in keypoints.RANGE_SEQUENCES:
        assert (REPO / "configs/render" / f"{keypoints.sequence_config(range_m, '640x360')}.yaml"
                ).is_file()  # fmt: skip
    # Where no render config shows the network the sequences at its size, one line and exit 2.
    monkeypatch.setitem(keypoints.RANGE_SEQUENCES, "12-20", "rnn-12-50-small")
    with pytest.raises(SystemExit) as exited:
        main(["--input", "640x360", "--sequences"])
    error = capsys.readouterr().err
    assert exited.value.code == 2 and "rnn-12-50-small-640-scored.yaml" in error
