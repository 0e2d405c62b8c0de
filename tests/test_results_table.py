"""The README's results table: what scripts/results_table.py writes from benchmarks.json, and
how it picks each row's record."""

import json

from tests.helpers import REPO, load_script

results_table = load_script("scripts/results_table.py")

MIRROR = results_table.ROWS[1]


def record(name, value, command="make gap", day="2026-12-17", **extra):
    return {"name": name, "value": value, "unit": "m", "command": command,
            "date": f"{day}T10:00:00+00:00", "machine": "AMD EPYC, 2 cores, Python 3.11.7",
            "precision": "32-true", **extra}  # fmt: skip


def row_of(text: str, label: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {label} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def test_the_readme_table_is_what_the_script_writes_from_benchmarks_json():
    readme = (REPO / "README.md").read_text()
    records = json.loads((REPO / "benchmarks.json").read_text())
    assert results_table.with_table(readme, records) == readme, "run make docs"


def test_a_fitted_rig_record_replaces_a_90_degree_one():
    old = [record("reproduce_yolo_mirror_recipe_test_rmse_m", 1.0, "make reproduce")]
    fitted = [
        record("gap_fitted_rig_mirror_cnn_test_rmse_m", 1.15),
        record("gap_fitted_rig_mirror_cnn_test_rmse_low_m", 1.10),
        record("gap_fitted_rig_mirror_cnn_test_rmse_high_m", 1.20),
    ]
    alone = row_of(results_table.table(old), MIRROR.label)
    assert alone[2:5] == ["old 90°", "3,251 pairs", "100.0"]
    both = row_of(results_table.table(old + fitted), MIRROR.label)
    assert both[2:6] == ["fitted 70°", "813 pairs", "115.0 [110.0, 120.0]", "—"]


def test_a_record_that_names_its_rig_overrides_its_family():
    rerun = [record("reproduce_yolo_mirror_recipe_test_rmse_m", 0.6, "make reproduce",
                    rig_hfov_deg=70.0)]  # fmt: skip
    gap = [record("gap_fitted_rig_mirror_cnn_test_rmse_m", 1.15)]
    cells = row_of(results_table.table(rerun + gap), MIRROR.label)
    assert cells[2:5] == ["fitted 70°", "3,251 pairs", "60.0"]


def test_missing_records_give_dashes_and_one_footnote_per_run():
    text = results_table.table([
        record("keypoints_train0_25_keypoint_test_rmse_m", 0.19, "make keypoints"),
        record("keypoints_train0_25_hybrid_test_rmse_m", 0.11, "make keypoints"),
        record("gap_fitted_rig_mirror_classical_test_rmse_m", 0.75, "make gap"),
        record("keypoints_train0_25_hybrid_test_median_m", 0.07, "make keypoints", "2026-12-18"),
    ])  # fmt: skip
    assert row_of(text, MIRROR.label)[2:] == ["—"] * 4 + ["8.36 (14.5)", "—"]
    assert row_of(text, "Stereo key points")[-1] == "[2]"
    assert row_of(text, "Hybrid: key points + SGBM + ICP at 320×180")[-1] == "[2][3]"
    footnotes = [line for line in text.splitlines() if line.startswith("- [")]
    assert footnotes == [
        "- [1] `make gap`: AMD EPYC, 2 cores, 32-true, 2026-12-17",
        "- [2] `make keypoints`: AMD EPYC, 2 cores, 32-true, 2026-12-17",
        "- [3] `make keypoints`: AMD EPYC, 2 cores, 32-true, 2026-12-18",
    ]


def test_the_newest_record_of_a_name_wins_and_a_skipped_one_is_missing():
    records = [
        record("gap_fitted_rig_mirror_cnn_test_rmse_m", 1.5, day="2026-12-10"),
        record("gap_fitted_rig_mirror_cnn_test_rmse_m", 1.2, day="2026-12-20"),
        record("gap_fitted_rig_mirror_cnn_test_median_m", None),
    ]
    cells = row_of(results_table.table(records), MIRROR.label)
    assert cells[4:6] == ["120.0", "—"]


def test_check_mode_says_stale_in_one_line(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"x\n{results_table.BEGIN}\nold\n{results_table.END}\n")
    records = tmp_path / "benchmarks.json"
    records.write_text("[]")
    args = ["--records", str(records), "--readme", str(readme)]
    assert results_table.main([*args, "--check"]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert results_table.main(args) == 0
    assert results_table.main([*args, "--check"]) == 0


def test_a_tracker_row_names_the_finish_and_the_bias_step_of_the_record_it_shows():
    stem = "tracker_12_50_last_frame"
    tracked = "SGBM + ICP, key-point start, tracked to the last frame"
    at_320 = [record(f"{stem}_rmse_m", 0.40, rig_hfov_deg=70.0, finish="320x180",
                     estimator=tracked)]  # fmt: skip
    text = results_table.table(at_320)
    assert "| Hybrid at 320×180, tracked (last frame), 12–50 m |" in text
    at_640 = [record(f"{stem}_rmse_m", 0.15, day="2026-12-25", rig_hfov_deg=70.0,
                     finish="640x360", estimator="SGBM + ICP, key-point start, bias off, "
                     "tracked to the last frame")]  # fmt: skip
    row = row_of(results_table.table(at_320 + at_640),
                 "Hybrid at 640×360, ICP's bias off, tracked (last frame), 12–50 m")  # fmt: skip
    assert row[4] == "15.0"
    averaged = [record(f"{stem}_rmse_m", 0.14, day="2026-12-26", rig_hfov_deg=70.0,
                       finish="640x360", estimator="SGBM + ICP and key points, averaged per "
                       "axis, tracked to the last frame")]  # fmt: skip
    row = row_of(
        results_table.table(at_640 + averaged),
        "Hybrid and key points averaged at 640×360, tracked (last frame), 12–50 m",
    )
    assert row[4] == "14.0"


def test_a_12_50_row_names_the_networks_input_where_it_is_not_320x180():
    stem = "keypoints_12_50_keypoint_test"
    at_640 = [record(f"{stem}_rmse_m", 0.165, rig_hfov_deg=70.0, finish="640x360",
                     input="640x360", estimator="Stereo key points")]  # fmt: skip
    row = row_of(results_table.table(at_640),
                 "Stereo key points (network at 640×360), 12–50 m")  # fmt: skip
    assert row[4] == "16.5"
    at_320 = [record(f"{stem}_rmse_m", 0.304, rig_hfov_deg=70.0, finish="640x360",
                     estimator="Stereo key points")]  # fmt: skip
    assert "| Stereo key points, 12–50 m |" in results_table.table(at_320)
