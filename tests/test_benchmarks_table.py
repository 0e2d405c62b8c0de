"""BENCHMARKS.md: wholly what scripts/benchmarks_table.py writes from benchmarks.json."""

import json

from tests.helpers import REPO, load_script

benchmarks_table = load_script("scripts/benchmarks_table.py")


def record(name, value, machine="AMD EPYC, 2 cores, Python 3.11.7", day="2026-12-17"):
    return {"name": name, "value": value, "unit": "ms", "command": "make bench",
            "date": f"{day}T10:00:00+00:00", "machine": machine}  # fmt: skip


def test_benchmarks_md_is_what_the_script_writes_from_benchmarks_json():
    records = json.loads((REPO / "benchmarks.json").read_text())
    text = (REPO / "BENCHMARKS.md").read_text()
    assert text == benchmarks_table.page(records), "run make docs"


def test_benchmarks_json_holds_only_the_latest_record_per_name_and_machine_type():
    records = json.loads((REPO / "benchmarks.json").read_text())
    assert len(benchmarks_table.latest(records)) == len(records)


def test_the_latest_record_per_name_and_machine_type_is_kept():
    xeon = "Intel(R) Xeon(R) Processor, 2 cores, Python 3.11.9"
    records = [
        record("latency_yolo_bs1_ms", 5.0, day="2026-12-10"),
        record("latency_yolo_bs1_ms", 4.0, day="2026-12-20"),
        record("latency_yolo_bs1_ms", 3.0, machine=xeon),
    ]
    kept = benchmarks_table.latest(records)
    assert [r["value"] for r in kept] == [4.0, 3.0]
    assert benchmarks_table.machine_type(kept[1]) == "Intel(R) Xeon(R) Processor, 2 cores"


def test_records_are_grouped_by_the_area_of_their_prefix():
    text = benchmarks_table.page([
        record("render_workbench_pairs_per_s", 3.5),
        record("gap_fitted_rig_mirror_cnn_test_rmse_m", 1.15),
        record("something_new", None),
    ])  # fmt: skip
    sections = [line for line in text.splitlines() if line.startswith("## ")]
    assert sections == ["## Rendering", "## make gap", "## Other"]
    assert "| something_new | skipped: not measured |" in text


def test_check_says_stale_in_one_line_and_prune_rewrites_the_records(tmp_path, capsys):
    records, markdown = tmp_path / "benchmarks.json", tmp_path / "BENCHMARKS.md"
    records.write_text(json.dumps([record("cnn_x", 2.0, day="2026-12-10"), record("cnn_x", 1.0)]))
    args = [str(records), str(markdown)]
    assert benchmarks_table.main([*args, "--check"]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert benchmarks_table.main([*args, "--prune"]) == 0
    assert [r["value"] for r in json.loads(records.read_text())] == [1.0]
    assert benchmarks_table.main([*args, "--check"]) == 0
