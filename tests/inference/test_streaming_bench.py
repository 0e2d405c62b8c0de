"""scripts/bench_latency.py: records of the agreed shape, and a clean refusal of bad input."""

import importlib.util
import json
import os
import sys

from tests.helpers import REPO

spec = importlib.util.spec_from_file_location("bench_latency", REPO / "scripts/bench_latency.py")
bench_latency = importlib.util.module_from_spec(spec)
sys.modules["bench_latency"] = bench_latency  # dataclasses look their module up there
_wait_policy = os.environ.get("OMP_WAIT_POLICY")
spec.loader.exec_module(bench_latency)  # sets a default OMP_WAIT_POLICY: undo it here
if _wait_policy is None:
    os.environ.pop("OMP_WAIT_POLICY", None)


def test_percentile_and_summary():
    values = [float(v) for v in range(1, 101)]
    assert bench_latency.percentile(values, 0.95) == 95.0
    records = bench_latency.summary("x", [3.0, 1.0, 2.0])
    assert [r["name"] for r in records] == ["x_median_ms", "x_p95_ms", "x_min_ms"]
    assert [r["value"] for r in records] == [2.0, 3.0, 1.0]
    assert {"name", "value", "unit", "command", "date"} <= set(records[0])


def test_a_cheap_cnn_is_timed_and_merged_into_the_output(tmp_path, capsys):
    out = tmp_path / "benchmarks.json"
    code = bench_latency.main(
        [
            "--cnns",
            "yolo_strided",
            "--iterations",
            "2",
            "--threads",
            "1",
            "--skip-stream",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    stored = {r["name"]: r for r in json.loads(out.read_text())}
    assert stored["cnn_yolo_strided_batch1_t1_median_ms"]["value"] > 0
    assert 0 < stored["cnn_yolo_strided_batch1_t1_cpu_median_ms"]["value"]
    assert {r["name"] for r in printed} == set(stored)
    # The key-point estimator's pair: network plus the whole geometry, at fp32.
    total = stored["latency_keypoint_pair_ms"]
    assert total["precision"] == "fp32" and total["value"] > 0
    network = stored["keypoint_pair_network_t1_median_ms"]["value"]
    assert stored["keypoint_pair_geometry_t1_median_ms"]["value"] > 0 and network > 0


def test_an_emulated_bf16_is_recorded_as_skipped_and_never_timed(monkeypatch):
    monkeypatch.setattr(bench_latency, "BF16_EMULATED", "bf16 is emulated on this CPU")

    def no_bf16(*args, **kwargs):
        raise AssertionError("a bf16 product was timed on a CPU that emulates it")

    monkeypatch.setattr(bench_latency.torch.Tensor, "bfloat16", no_bf16)
    records = {r["name"]: r for r in bench_latency.bench_machine([1])}
    gemm = records["machine_bf16_gemm_t1_gflops"]
    assert gemm["value"] is None and gemm["skipped"] == "bf16 is emulated on this CPU"
    assert records["machine_sgemm_t1_gflops"]["value"] > 0


def test_bad_arguments_exit_2(capsys):
    assert bench_latency.main(["--cnns", "resnet"]) == 2
    assert bench_latency.main(["--threads", "two"]) == 2
    assert "error:" in capsys.readouterr().err
