"""scripts/profile_hybrid.py: the live estimator's stages per pair, on a fake set."""

import json

import torch

from stereo_lightning.estimator.weights import EstimatorWeights
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.models.keypoint import KeypointNet
from stereo_lightning.testing import write_fake_dataset
from tests.estimator.test_estimator import SIZE, with_x_range
from tests.helpers import load_script

profile_hybrid = load_script("scripts/profile_hybrid.py")


def fake_set_and_weights(tmp_path):
    """A fake pair set with the card's range, and an untrained tiny network's weights for it."""
    data = with_x_range(write_fake_dataset(tmp_path / "set", size=SIZE))
    torch.manual_seed(0)
    network = KeypointNet(len(template("a10")[1]), (3, SIZE[1], SIZE[0]), width=4)
    card = json.loads((data / "dataset.json").read_text())
    state = {k: v.numpy() for k, v in network.state_dict().items()}
    return data, EstimatorWeights(state, {"family": "a10", "card": card}).save(tmp_path / "w.npz")


def test_every_stage_is_recorded_with_the_error_and_a_bad_argument_is_one_line(tmp_path, capsys):
    data, weights = fake_set_and_weights(tmp_path)
    out = tmp_path / "bench.json"
    args = ["--data", str(data), "--split", "all", "--pairs", "6", "--weights", str(weights)]
    assert profile_hybrid.main([*args, "--out", str(out)]) == 0
    records = {r["name"]: r for r in json.loads(out.read_text())}
    for stage in profile_hybrid.STAGES:
        assert f"hybrid_pair_{stage}_p95_ms_64x36" in records
    total = records["latency_hybrid_pair_64_p95_ms"]
    assert total["pairs"] == 6 and total["finish"] == "sgbm-icp" and total["precision"] == "fp32"
    assert records["hybrid_pair_median_m_64x36"]["value"] >= 0
    capsys.readouterr()
    assert profile_hybrid.main([*args, "--checkpoint", str(weights)]) == 2
    assert capsys.readouterr().err.count("\n") == 1

    # A sequence set's frames are tracked: its records are the stream's.
    sequences = with_x_range(write_fake_dataset(tmp_path / "seq", kind="sequence", size=SIZE))
    args = ["--data", str(sequences), "--split", "all", "--pairs", "8", "--weights", str(weights)]
    assert profile_hybrid.main([*args, "--out", str(out)]) == 0
    records = {r["name"]: r for r in json.loads(out.read_text())}
    assert "latency_hybrid_stream_64_p95_ms" in records
    assert 0 <= records["hybrid_stream_sensed_ahead_fraction_64x36"]["value"] <= 1


def test_two_live_rules_answer_every_pair_and_the_live_one_is_restored(tmp_path, capsys):
    """scripts/compare_live_rules.py: both rules on every pair, side by side; afterwards the
    estimator's rule is the live one again."""
    import stereo_lightning.estimator.estimator as live

    compare = load_script("scripts/compare_live_rules.py")
    data, weights = fake_set_and_weights(tmp_path)
    one_thread = live.one_blas_thread
    for against in ("batch", "margin3", "budget4"):
        args = ["--data", str(data), "--split", "train", "--pairs", "4", "--weights", str(weights)]
        assert compare.main([*args, "--against", against]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert lines[1].split()[0] == "live" and lines[2].split()[0] == against
        assert all("p95" in line and "RMSE" in line for line in lines[1:])
    assert live.one_blas_thread is one_thread
    assert compare.main(["--data", str(data), "--split", "nowhere", "--weights", str(weights)]) == 2
