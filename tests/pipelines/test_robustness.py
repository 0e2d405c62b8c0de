"""`make robustness`: sweeps, the doubling level, and a whole run on a tiny fake dataset."""

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.pipelines.robustness import (
    RobustnessError,
    Sweep,
    doubling_level,
    load_sweeps,
)
from stereo_lightning.pipelines.robustness import main as robustness_main
from stereo_lightning.testing import write_card_only, write_fake_dataset
from tests.helpers import miscalibrated_copy
from tests.tiny_fit import fit_tiny_cnn

SMALL = (64, 36)


def test_the_default_sweeps_load_with_five_levels_each():
    sweeps = load_sweeps("configs/robustness/sweeps.yaml")
    assert [s.label for s in sweeps] == [
        "sensor_noise", "exposure", "gamma", "motion_blur", "haze", "jpeg", "lens_distortion"
    ]  # fmt: skip
    gamma = next(s for s in sweeps if s.label == "gamma")
    assert gamma.kind == "exposure" and gamma.step(2.0) == {"kind": "exposure", "gamma": 2.0}
    assert all(len(s.values) >= 5 for s in sweeps)


def test_the_exposure_only_sweeps_are_the_default_ones_levels():
    default = {s.label: s for s in load_sweeps("configs/robustness/sweeps.yaml")}
    quick = load_sweeps("configs/robustness/exposure.yaml")
    assert [s.label for s in quick] == ["exposure", "gamma"]
    assert all(s == default[s.label] for s in quick)  # rows comparable with the full sweep's


@pytest.mark.parametrize(
    ("sweeps", "match"),
    [
        ({"sweeps": {"fog": {"parameter": "x", "values": [1], "none": 0}}}, "unknown degradation"),
        ({"sweeps": {"jpeg": {"parameter": "quality", "values": [500], "none": 100}}}, "outside"),
        ({"sweeps": {"jpeg": {"parameter": "quality", "none": 100}}}, "values: required"),
        ({"sweeps": {"jpeg": {"parameter": "q", "values": [5], "none": 100}}}, "unknown key"),
        (
            {"sweeps": {"jpeg": {"parameter": "quality", "values": [5], "none": 1, "lvl": 2}}},
            "lvl: unknown key",
        ),
        ({"levels": {}}, "expected one key"),
    ],
)
def test_a_bad_sweeps_config_names_the_problem(tmp_path, sweeps, match):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(sweeps))
    with pytest.raises(RobustnessError, match=match):
        load_sweeps(path)


def test_the_doubling_level_is_interpolated_between_the_levels_around_it():
    sweep = Sweep("jpeg", "quality", (80, 40, 20), none=100)
    # 1.0 clean, 1.5 at 80, 3.0 at 40: 2.0 is a third of the way from 80 to 40.
    assert doubling_level(sweep, [1.0, 1.5, 3.0, 4.0]) == pytest.approx(80 - 40 / 3)
    assert doubling_level(sweep, [1.0, 1.1, 1.2, 1.9]) is None
    assert doubling_level(sweep, [1.0, 2.0, 3.0, 4.0]) == pytest.approx(80)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("robust")
    data = write_fake_dataset(base / "clean", name="clean", size=SMALL)
    return fit_tiny_cnn(base, data, max_epochs=2, dataset_name="clean")


@pytest.fixture(scope="module")
def first_sweep(tiny_run):
    """One robustness run of two sweeps (its report checked below, its reruns after)."""
    base = tiny_run["base"]
    sweeps = base / "sweeps.yaml"
    sweeps.write_text(yaml.safe_dump({"sweeps": {
        "jpeg": {"parameter": "quality", "values": [5], "none": 100},
        "haze": {"parameter": "beta_per_m", "values": [0.01], "none": 0},
    }}))  # fmt: skip
    args = ["--data", str(tiny_run["data"]), "--ckpts", str(tiny_run["ckpt"]),
            "--labels", "tiny", "--sweeps", str(sweeps), "--out", str(base / "report"),
            "--work", str(base / "work"), "--workers", "1"]  # fmt: skip
    assert robustness_main(args) == 0
    return {"base": base, "sweeps": sweeps, "args": args}


def test_a_sweep_scores_every_model_at_every_level(first_sweep):
    base = first_sweep["base"]
    report = json.loads((base / "report" / "report.json").read_text())
    assert report["models"] == ["tiny", "SGBM + ICP"]
    assert "depth pass" in report["skipped"]["haze"]
    jpeg = report["sweeps"]["jpeg"]
    for label in report["models"]:
        assert len(jpeg["rmse_m"][label]) == 2  # clean and quality 5
        assert all(row["count"] == 4 for row in jpeg["metrics"][label])  # the 4 test pairs
    # quality 5 wrecks the fine edges SGBM matches on; the clean images are untouched.
    assert jpeg["rmse_m"]["SGBM + ICP"][1] != jpeg["rmse_m"]["SGBM + ICP"][0]
    assert (base / "report" / "jpeg.png").stat().st_size > 10_000
    assert (base / "report" / "contact_sheet.png").stat().st_size > 5_000
    text = (base / "report" / "report.md").read_text()
    assert "## Where the RMSE doubles" in text and "| jpeg | quality |" in text
    card = json.loads(next((base / "work").glob("jpeg-1-*/dataset.json")).read_text())
    assert card["splits"] == {"test": {"sequences": 4, "frames": 4}}


def test_a_rerun_redoes_nothing_and_a_changed_level_is_a_new_copy(first_sweep, capsys):
    base, args = first_sweep["base"], first_sweep["args"]
    capsys.readouterr()
    assert robustness_main(args) == 0
    assert "…" not in capsys.readouterr().out  # every step's output existed: nothing ran

    # A changed level is a new copy, never the stale one under the same kind and index;
    # an unchanged level is not made again.
    first_sweep["sweeps"].write_text(yaml.safe_dump({"sweeps": {
        "jpeg": {"parameter": "quality", "values": [20], "none": 100}}}))  # fmt: skip
    assert robustness_main(args) == 0
    ran = capsys.readouterr().out
    assert "degrade jpeg level 1 …" in ran and "predict tiny on clean" not in ran
    assert len(list((base / "work").glob("jpeg-1-*"))) == 2


def test_a_checkpoint_outside_a_run_folder_is_one_line(tiny_run, tmp_path, capsys):
    loose = tmp_path / "loose.ckpt"
    loose.write_bytes(tiny_run["ckpt"].read_bytes())
    code = robustness_main(
        [
            "--data",
            str(tiny_run["data"]),
            "--ckpts",
            str(loose),
            "--out",
            str(tmp_path / "r"),
            "--work",
            str(tmp_path / "w"),
        ]
    )
    assert code == 2
    assert "not in a run folder with its config.yaml" in capsys.readouterr().err
    assert not (tmp_path / "r").exists() and not (tmp_path / "w").exists()


@pytest.fixture(scope="module")
def calibrated(tiny_run):
    """The tiny set re-rendered with a drifted right camera (its pixels the clean ones)."""
    return miscalibrated_copy(tiny_run["data"], tiny_run["base"] / "calibrated")


def rendered_jpeg_args(tiny_run, rendered: Path, sweeps_name: str) -> list[str]:
    """robustness's arguments for the tiny run with one JPEG level (first_sweep's, so its
    report folder's files are reused) and ``rendered`` as the re-rendered set."""
    base = tiny_run["base"]
    sweeps = base / sweeps_name
    sweeps.write_text(yaml.safe_dump({"sweeps": {
        "jpeg": {"parameter": "quality", "values": [5], "none": 100}}}))  # fmt: skip
    return ["--data", str(tiny_run["data"]), "--ckpts", str(tiny_run["ckpt"]),
            "--labels", "tiny", "--sweeps", str(sweeps), "--out", str(base / "report"),
            "--work", str(base / "work"), "--workers", "1",
            "--rendered-data", str(rendered)]  # fmt: skip


def test_the_calibration_section_scores_every_model_and_sgbm_told_the_true_rig(
    tiny_run, first_sweep, calibrated
):
    # first_sweep's level, in its report folder: only the re-rendered set's predictions are new
    args = rendered_jpeg_args(tiny_run, calibrated, "no-sweeps.yaml")
    out = tiny_run["base"] / "report"
    assert robustness_main(args) == 0
    (section,) = json.loads((out / "report.json").read_text())["rendered"]
    assert section["samples"] == 4 and section["largest_rig_error"]["right_yaw_error_deg"] == 0.4
    assert set(section["rows"]) == {"tiny", "SGBM + ICP"}
    sgbm = section["rows"]["SGBM + ICP"]
    # The pixels are perfect, so SGBM assuming the nominal rig scores as on the clean split,
    # and told of a turn that is not there it warps the right image and scores otherwise.
    assert sgbm["rendered"]["rmse_m"] == pytest.approx(sgbm["clean"]["rmse_m"])
    assert sgbm["told_true_rig"]["rmse_m"] != pytest.approx(sgbm["clean"]["rmse_m"])
    assert "told_true_rig" not in section["rows"]["tiny"]
    text = (out / "report.md").read_text()
    assert "## Re-rendered: calibrated" in text and "told the true rig" in text


def test_the_hybrid_from_a_model_is_one_more_row_everywhere_and_told_the_true_rig(
    tiny_run, first_sweep, calibrated, capsys
):
    # first_sweep's folder: the model's and SGBM + ICP's files there are reused (a test of a
    # minute otherwise), the hybrids are new.
    args = rendered_jpeg_args(tiny_run, calibrated, "jpeg-only.yaml")
    base, out = tiny_run["base"], tiny_run["base"] / "report"
    assert robustness_main([*args, "--hybrid-from", "other"]) == 2
    assert "--hybrid-from: 'other' is not one of --labels" in capsys.readouterr().err
    assert robustness_main([*args, "--hybrid-from", "tiny"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["models"] == ["tiny", "SGBM + ICP", "SGBM + ICP from tiny"]
    assert [
        row["count"] for row in report["sweeps"]["jpeg"]["metrics"]["SGBM + ICP from tiny"]
    ] == [
        4,
        4,
    ]
    (section,) = report["rendered"]
    assert "told_true_rig" in section["rows"]["SGBM + ICP from tiny"]
    hybrids = sorted((out / "predictions").glob("*/hybrid-tiny-*.parquet"))
    assert len(hybrids) == 4  # clean, jpeg 5, the re-render, and it told the true rig
    assert "| SGBM + ICP from tiny |" in (out / "report.md").read_text()

    # A trust bound on the hybrids' learned σ: refused when not positive, else a copy of its
    # own beside the unbounded one (the file name says the bound).
    assert robustness_main([*args, "--hybrid-from", "tiny", "--hybrid-trust-sigma-m", "0"]) == 2
    assert "--hybrid-trust-sigma-m: must be positive" in capsys.readouterr().err

    # ICP's bias fitted on a clean hybrid's validation rows: a bias-off twin of each hybrid
    # row, its files the hybrid's with the fit taken off every ICP row.
    from stereo_lightning.classical.bias import AxisBias, fit_bias_from

    clean = base / "clean-hybrid.parquet"
    rng = np.random.default_rng(0)
    true = np.c_[rng.uniform(12, 20, 60), rng.uniform(-6, 6, 60), rng.uniform(-4, 6, 60)]
    paths = {"path": np.array(["classical"] * 60)}
    pq.write_table(predictions_table(np.arange(60), true * 1.01 + 0.02, true, "val", extra=paths),
                   clean)  # fmt: skip
    bias = fit_bias_from(pq.read_table(clean))
    assert robustness_main([*args, "--hybrid-bias-from", str(clean)]) == 2
    assert "--hybrid-bias-from needs --hybrid-from" in capsys.readouterr().err
    missing = ["--hybrid-from", "tiny", "--hybrid-bias-from", str(base / "none.parquet")]
    assert robustness_main([*args, *missing]) == 2
    assert "no such predictions file" in capsys.readouterr().err
    assert robustness_main([*args, "--hybrid-from", "tiny", "--hybrid-bias-from", str(clean)]) == 0
    report = json.loads((out / "report.json").read_text())
    off = "SGBM + ICP from tiny, bias off"
    assert report["models"] == ["tiny", "SGBM + ICP", "SGBM + ICP from tiny", off]
    (section,) = report["rendered"]
    assert "told_true_rig" in section["rows"][off]
    twins = sorted((out / "predictions").glob("*/hybrid-tiny-*-bias-*.parquet"))
    assert len(twins) == 4
    for twin in twins:
        source = pq.read_table(twin.with_name(twin.name.split("-bias-")[0] + ".parquet"))
        found = pq.read_table(twin)
        assert AxisBias.from_json(found.schema.metadata[b"stereo_lightning.bias"]) == bias
        icp = np.isin(source.column("path").to_pylist(), ["classical", "classical-from-learned"])
        before = np.stack([source.column(c).to_numpy() for c in ("x_pred", "y_pred", "z_pred")], 1)
        after = np.stack([found.column(c).to_numpy() for c in ("x_pred", "y_pred", "z_pred")], 1)
        np.testing.assert_allclose(after[icp], bias.correct(before[icp]))
        np.testing.assert_array_equal(after[~icp], before[~icp])


def test_a_hybrid_trust_bound_runs_a_copy_of_its_own_with_the_bound(tmp_path, monkeypatch):
    from dataclasses import replace

    from stereo_lightning.pipelines import robustness, robustness_steps

    ran = []
    monkeypatch.setattr(
        robustness_steps, "run_step", lambda label, args, log, program: ran.append(args)
    )
    data, start = tmp_path / "clean", tmp_path / "kp.parquet"
    start.write_bytes(b"x")
    s = robustness.Settings(data, "test", 10, {}, tmp_path / "out", tmp_path / "work", 1)
    plain = robustness.classical_predictions(s, data, False, start=("kp", start))
    bounded = robustness.classical_predictions(
        replace(s, hybrid_trust_sigma_m=0.3), data, False, start=("kp", start)
    )
    assert plain != bounded and bounded.name.endswith("-trust0.3.parquet")
    assert "--trust-sigma-m" not in ran[0]
    assert ran[1][ran[1].index("--trust-sigma-m") + 1] == "0.3"


def test_a_rerender_of_other_poses_is_refused_in_one_line(tiny_run, tmp_path, capsys):
    other = miscalibrated_copy(tiny_run["data"], tmp_path / "other")
    card = json.loads((other / "dataset.json").read_text())
    write_card_only(other, {**card, "seed": card["seed"] + 1})
    args = ["--data", str(tiny_run["data"]), "--out", str(tmp_path / "r"),
            "--work", str(tmp_path / "w"), "--rendered-data", str(other)]  # fmt: skip
    assert robustness_main(args) == 2
    assert "so its poses are others" in capsys.readouterr().err.strip()
    assert not (tmp_path / "r").exists()


def test_only_a_model_with_a_rig_to_be_told_is_predicted_told_the_true_rig(tmp_path):
    from stereo_lightning.pipelines.robustness import can_be_told_the_rig

    found = {}
    for name, data_class in (
        ("kp", "stereo_lightning.data.keypoint_data.KeypointPairDataModule"),
        ("cnn", "stereo_lightning.data.datamodules.StereoPairDataModule"),
    ):
        checkpoint = tmp_path / name / "run" / "checkpoints" / "best.ckpt"
        checkpoint.parent.mkdir(parents=True)
        checkpoint.write_bytes(b"")
        (tmp_path / name / "run" / "config.yaml").write_text(
            yaml.safe_dump({"data": {"class_path": data_class}})
        )
        found[name] = can_be_told_the_rig(checkpoint)
    assert found == {"kp": True, "cnn": False}
