"""`make reproduce SCALE=small` end to end on real renders, killed once and continued."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.helpers import REPO


def command(tmp_path):
    return [
        sys.executable, "-m", "stereo_lightning.pipelines.reproduce", "--scale", "small",
        "--out", str(tmp_path / "report"), "--runs", str(tmp_path / "runs"),
        "--datasets", str(tmp_path / "datasets"), "--workers", "1", "--pose", "--keypoints",
    ]  # fmt: skip


@pytest.mark.slow
def test_small_reproduction_survives_a_kill_and_writes_its_report(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "2"}
    started = subprocess.Popen(
        command(tmp_path), cwd=REPO, env=env, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    last = tmp_path / "runs" / "yolo-thesis" / "run" / "checkpoints" / "last.ckpt"
    deadline = time.monotonic() + 600
    while not last.exists() and started.poll() is None and time.monotonic() < deadline:
        time.sleep(0.5)
    os.killpg(started.pid, signal.SIGKILL)  # the orchestrator and the fit it runs
    started.wait()
    assert last.exists(), "the first fit never finished an epoch"

    result = subprocess.run(command(tmp_path), cwd=REPO, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["pairs"]["sgbm_icp"]["count"] == report["pairs"]["yolo"]["count"] > 0
    assert (
        report["sequences"]["cnn_lstm"]["count"] == report["sequences"]["cnn_last_frame"]["count"]
    )
    assert report["learning_curve"]["exponent"] is not None
    text = (tmp_path / "report" / "report.md").read_text()
    for row in ("SGBM + ICP", "CNN on the last frame", "CNN-LSTM Transfer-train", "median cm",
                "predicting zero rotation", "calibrated on validation"):  # fmt: skip
        assert row in text
    assert report["pose"]["zero_rotation"]["rotation_rmse_deg"] > 0
    # Beyond the thesis: the key points and the hybrid, on the pairs and the last frames.
    beyond = report["keypoints"]
    assert set(beyond["models"]) >= {"Stereo key points", "SGBM + ICP, key-point start"}
    last = beyond["sequences"]["models"]
    assert (
        last["Stereo key points, last frame"]["count"] == report["sequences"]["cnn_lstm"]["count"]
    )
    assert "## Beyond the thesis" in text and "Stereo key points, last frame" in text
    finished = report["keypoints_finish"]  # the same network, SGBM + ICP on the 640 render
    assert finished["scored_on"].endswith("-640-scored") and finished["finish_size"] == [640, 360]
    assert finished["sequences"]["data"].endswith("-640-scored")  # the tracked finish too
    assert finished["fit"] == beyond["fit"]  # the fit reused, not trained again
    resumed = (tmp_path / "report" / "logs" / "fit-yolo-thesis.log").read_text()
    assert "--ckpt_path" in resumed  # the second invocation continued the killed fit
