"""scripts/bench_classical.py --trust-from: the live hybrid is timed with the trust bound it is
scored with, the record names the bound, and a file that cannot give one is one line."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.testing import write_fake_dataset
from tests.helpers import load_script

bench_classical = load_script("scripts/bench_classical.py")


@pytest.fixture
def dataset(tmp_path):
    return write_fake_dataset(tmp_path / "data", name="fake-bench", size=(64, 36))


def _keypoint_file(dataset, path, split="val", flags=True):
    """A learned file of ``split`` rows with σ 0.1 m per axis (‖σ‖ 0.173 m), vouched for
    (``low_confidence`` False) when ``flags``, without the column otherwise."""
    rows = read_manifest(dataset).to_pylist()[:6]
    true = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    extra = {f"sigma_{a}_m": np.full(len(rows), 0.1) for a in "xyz"}
    if flags:
        extra["low_confidence"] = np.zeros(len(rows), dtype=bool)
    pq.write_table(
        predictions_table([r["sample_id"] for r in rows], true, true, split, extra=extra), path
    )
    return path


def test_the_hybrid_is_timed_with_the_bound_of_the_key_points_validation_rows(
    dataset, tmp_path, monkeypatch
):
    asked = []

    def timed(root, pairs, checkpoint, trust_sigma_m=None, window_margin_m=None):
        asked.append((trust_sigma_m, window_margin_m))
        return [], [12.0, 14.0]

    monkeypatch.setattr(bench_classical, "bench_dataset", lambda root, pairs: [])
    monkeypatch.setattr(bench_classical, "bench_hybrid", timed)
    out = tmp_path / "benchmarks.json"
    trust = _keypoint_file(dataset, tmp_path / "keypoints.parquet")
    argv = ["--data", str(dataset), "--hybrid", "--trust-from", str(trust), "--out", str(out)]
    assert bench_classical.main([*argv, "--window-margin-m", "1.0"]) == 0
    assert asked == [(pytest.approx(0.1 * np.sqrt(3)), 1.0)]
    latency = {r["name"]: r for r in json.loads(out.read_text())}["latency_hybrid_pair_ms"]
    assert latency["value"] == 13.0
    assert latency["trust_sigma_m"] == pytest.approx(0.1 * np.sqrt(3))
    assert latency["weights"] == "random" and latency["window_margin_m"] == 1.0
    assert bench_classical.main([*argv, "--window-margin-m", "-1"]) == 2


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d, p: p, "no such predictions file"),
        (lambda d, p: _keypoint_file(d, p, flags=False), "no σ, no low_confidence"),
        (lambda d, p: _keypoint_file(d, p, split="test"), "no validation rows"),
    ],
    ids=["missing", "without-flags", "without-validation-rows"],
)
def test_a_file_that_gives_no_bound_is_one_line_before_anything_is_timed(
    dataset, tmp_path, monkeypatch, capsys, make, message
):
    def never(*args, **kwargs):
        raise AssertionError("timed before the trust file was checked")

    monkeypatch.setattr(bench_classical, "bench_dataset", never)
    trust = make(dataset, tmp_path / "keypoints.parquet")
    argv = ["--data", str(dataset), "--hybrid", "--trust-from", str(trust)]
    assert bench_classical.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(trust) in err[0]
