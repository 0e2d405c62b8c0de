"""The estimator's weights file, its Python API and `stereo-lightning estimate`, on a fake set
with an untrained network (the shipped model's figures: test_shipped_estimator.py)."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from stereo_lightning.errors import InputError
from stereo_lightning.estimator import Estimator
from stereo_lightning.estimator.cli import main as estimate_main
from stereo_lightning.estimator.weights import EstimatorWeights, WeightsError
from stereo_lightning.evaluation.predictions import read_predictions
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.models.keypoint import KeypointNet
from stereo_lightning.testing import write_card_only, write_fake_dataset

SIZE = (64, 36)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return with_x_range(write_fake_dataset(tmp_path_factory.mktemp("estimate") / "set", size=SIZE))


def with_x_range(root):
    """A fake set's card with the sampling range SGBM's disparity range is drawn from."""
    card = json.loads((root / "dataset.json").read_text())
    card.pop("digest", None)
    card.setdefault("config", {}).setdefault("sampling", {})["x_range_m"] = [12.0, 20.0]
    write_card_only(root, card)
    return root


@pytest.fixture(scope="module")
def weights(dataset, tmp_path_factory):
    torch.manual_seed(0)
    network = KeypointNet(len(template("a10")[1]), (3, SIZE[1], SIZE[0]), width=4)
    state = {k: v.numpy() for k, v in network.state_dict().items()}
    card = json.loads((dataset / "dataset.json").read_text())
    metadata = {"family": "a10", "card": card, "keypoint_sigma_temperature": 2.0,
                "trust_sigma_m": 0.5, "model_card": {"data": "fake"},
                "finishes": {"64x36": {"sigma_temperature": 3.0, "icp_bias": None}}}  # fmt: skip
    return EstimatorWeights(state, metadata).save(tmp_path_factory.mktemp("w") / "w.npz")


def test_weights_round_trip_as_plain_arrays(weights):
    found = EstimatorWeights.load(weights)
    with np.load(weights, allow_pickle=False) as raw:  # no pickle needed to read any of it
        assert set(raw.files) == {*found.state, "__metadata__"}
    assert found.metadata["finishes"]["64x36"]["sigma_temperature"] == 3.0


def test_weights_of_anything_else_are_refused_in_one_line(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(WeightsError, match="no 'stereo-lightning estimator weights 1'"):
        EstimatorWeights.load(tmp_path / "other.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(WeightsError, match="not an estimator weights file"):
        EstimatorWeights.load(tmp_path / "text.npz")
    with pytest.raises(WeightsError, match="must be a numeric array"):
        EstimatorWeights({"a": np.array([object()])}).save(tmp_path / "bad.npz")


def test_estimate_scales_sigma_by_its_paths_temperature(dataset, weights):
    import cv2

    left = cv2.imread(str(next((dataset / "images").rglob("*left*.png"))))[:, :, ::-1]
    right = cv2.imread(str(next((dataset / "images").rglob("*right*.png"))))[:, :, ::-1]
    alone = Estimator.load(weights, dataset / "dataset.json", finish="none")
    found = alone.estimate(left.copy(), right.copy())
    assert found["path"] == "learned" and len(found["position"]) == 3
    raw = alone.learned(left.copy(), right.copy())["sigma_m"]
    assert found["sigma_m"] == pytest.approx(2.0 * np.asarray(raw))
    alone.weights.metadata["keypoint_sigma_temperature"] = [2.0, 0.5, 1.0]  # one per axis
    per_axis = alone.estimate(left.copy(), right.copy())["sigma_m"]
    assert per_axis == pytest.approx(np.array([2.0, 0.5, 1.0]) * np.asarray(raw))
    hybrid = Estimator.load(weights, dataset / "dataset.json")
    answer = hybrid.estimate(left.copy(), right.copy())
    assert answer["path"] in {"learned", "classical", "classical-from-learned", "learned-over-icp"}
    assert {"learned_ms", "sensing_ms", "fit_ms", "total_ms"} <= set(answer["timings_ms"])
    assert answer["sigma_calibrated"] and hybrid.finish_calibration()["sigma_temperature"] == 3.0


def test_the_hybrid_is_averaged_with_the_key_points_where_the_weights_say_how(
    dataset, weights, tmp_path
):
    import cv2

    found = EstimatorWeights.load(weights)
    averaging = {"second_weight": [0.25, 0.5, 1.0], "sigma_temperature": [1.0, 2.0, 4.0]}
    finishes = {"64x36": {**found.metadata["finishes"]["64x36"], "averaging": averaging}}
    with_averaging = EstimatorWeights(found.state, {**found.metadata, "finishes": finishes})
    with_averaging = with_averaging.save(tmp_path / "averaging.npz")
    left = cv2.imread(str(next((dataset / "images").rglob("*left*.png"))))[:, :, ::-1]
    right = cv2.imread(str(next((dataset / "images").rglob("*right*.png"))))[:, :, ::-1]
    card = dataset / "dataset.json"
    alone = Estimator.load(with_averaging, card, average=False)
    hybrid = alone.estimate(left.copy(), right.copy())
    learned = alone.learned(left.copy(), right.copy())
    answer = Estimator.load(with_averaging, card).estimate(left.copy(), right.copy())
    assert answer["averaged"] and not hybrid["averaged"] and answer["path"] == hybrid["path"]
    w = np.array(averaging["second_weight"])
    expected = (1 - w) * np.array(hybrid["position"]) + w * np.asarray(learned["position"])
    assert answer["position"] == pytest.approx(expected)
    raw_hybrid_sigma = np.array(hybrid["sigma_m"]) / 3.0  # the hybrid's own temperature
    expected_sigma = np.array(averaging["sigma_temperature"]) * np.hypot(
        (1 - w) * raw_hybrid_sigma, w * np.asarray(learned["sigma_m"])
    )  # fmt: skip
    assert answer["sigma_m"] == pytest.approx(expected_sigma)
    assert answer["attitude_deg"] == pytest.approx(hybrid["attitude_deg"])  # the hybrid's
    unchanged = Estimator.load(weights, card).estimate(left.copy(), right.copy())
    assert not unchanged["averaged"]  # weights without averaging answer as before
    by_variance = {"method": "inverse-variance", "temperatures": [[2.0] * 3, [0.5] * 3],
                   "sigma_temperature": [1.0] * 3}  # fmt: skip
    finishes["64x36"]["averaging"] = by_variance
    weighted = EstimatorWeights(found.state, {**found.metadata, "finishes": finishes})
    answer = Estimator.load(weighted.save(tmp_path / "variance.npz"), card).estimate(left, right)
    v1, v2 = (2.0 * raw_hybrid_sigma) ** 2, (0.5 * np.asarray(learned["sigma_m"])) ** 2
    expected = (v2 * np.array(hybrid["position"]) + v1 * np.asarray(learned["position"])) / (
        v1 + v2
    )
    assert answer["position"] == pytest.approx(expected)
    assert answer["sigma_m"] == pytest.approx(np.sqrt(v1 * v2 / (v1 + v2)))


class FakeHybrid:
    """HybridPairPredictor's contract: ICP answers every other pair, with ``bias`` taken off
    where it is set."""

    def __init__(self, bias):
        self.bias, self.calls = bias, 0

    def __call__(self, left, right):
        self.calls += 1
        icp = self.calls % 2 == 1
        position = np.array([15.0 + self.calls, 1.0, 0.5])
        if icp and self.bias is not None:
            position = self.bias.correct(position)
        return {"position": position, "sigma_m": np.full(3, 0.05),
                "path": "classical-from-learned" if icp else "learned",
                "learned_position": np.array([15.0, 1.0, 0.5]), "learned_sigma_m": np.ones(3),
                "timings_ms": {"total_ms": 25.0}}  # fmt: skip


def test_the_live_answers_are_the_hybrids_with_its_bias_left_on_for_the_time(dataset):
    from types import SimpleNamespace

    from stereo_lightning.classical.bias import AxisBias
    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator.calibrate import bias_off, live_answers

    bias = AxisBias((0.5, 0.0, 0.0), (1.0, 0.0, 0.0), 40)
    estimator = SimpleNamespace(hybrid=FakeHybrid(bias))
    data = Dataset(dataset)
    answers = live_answers(estimator, data, "test")
    assert estimator.hybrid.bias is bias  # put back
    assert answers.icp.tolist() == [True, False, True, False]
    assert answers.position[:, 0].tolist() == [16.0, 17.0, 18.0, 19.0]  # the bias left on
    truth = [r["x"] for r in data.manifest(["split", "x"]).to_pylist() if r["split"] == "test"]
    assert answers.true[:, 0].tolist() == truth and answers.latency_ms.tolist() == [25.0] * 4
    taken_off = bias_off(answers, bias)
    assert taken_off[:, 0].tolist() == [16.0 - 9.0, 17.0, 18.0 - 10.0, 19.0]
    assert len(live_answers(estimator, data, "test", limit=2)) == 2
    with pytest.raises(Exception, match="split 'holdout' is empty"):
        live_answers(estimator, data, "holdout")


def test_estimate_writes_what_evaluate_reads_and_one_json_line_per_pair(
    dataset, weights, tmp_path, capsys
):
    out = tmp_path / "p.parquet"
    args = ["--data", str(dataset), "--split", "test", "--out", str(out),
            "--weights", str(weights), "--finish", "none"]  # fmt: skip
    assert estimate_main(args) == 0
    found = read_predictions(out, "estimator")
    assert len(found.sample_ids) == 4 and found.sigma is not None
    assert set(pq.read_table(out).column("path").to_pylist()) == {"learned"}
    assert estimate_main(args) == 2  # a second run does not replace the first
    capsys.readouterr()
    image = sorted((dataset / "images").rglob("*.png"))
    left = next(p for p in image if "left" in p.name)
    right = next(p for p in image if "right" in p.name)
    assert estimate_main(["--left", str(left), "--right", str(right), "--card",
                          str(dataset / "dataset.json"), "--weights", str(weights),
                          "--finish", "none"]) == 0  # fmt: skip
    line = json.loads(capsys.readouterr().out.strip())
    assert line["finish"] == "none" and len(line["sigma_m"]) == 3


def test_the_cascade_is_an_option_of_the_estimator_and_its_predictions_say_so(
    dataset, weights, tmp_path
):
    from stereo_lightning.inference.cascade import CascadeKeypointPredictor

    card = dataset / "dataset.json"
    assert Estimator.load(weights, card, "none", cascade_from_m=25.0).cascade_from_m == 25.0
    assert Estimator.load(weights, card, "none").cascade_from_m is None
    out = tmp_path / "c.parquet"
    assert estimate_main(["--data", str(dataset), "--out", str(out), "--weights", str(weights),
                          "--finish", "none", "--cascade"]) == 0  # fmt: skip
    model = pq.read_schema(out).metadata[b"stereo_lightning.model"].decode()
    assert model == "estimator finish=none cascade=25m"
    assert estimate_main(["--data", str(dataset), "--out", str(out), "--weights", str(weights),
                          "--finish", "none", "--cascade", "30", "--overwrite"]) == 0  # fmt: skip
    assert pq.read_schema(out).metadata[b"stereo_lightning.model"].endswith(b"cascade=30m")
    with pytest.raises(InputError, match="must be positive"):
        Estimator.load(weights, dataset / "dataset.json", "none", cascade_from_m=0.0)
    hybrid = Estimator.load(weights, dataset / "dataset.json", cascade_from_m=25.0)
    assert isinstance(hybrid.hybrid.learned, CascadeKeypointPredictor)  # the finish starts there


def test_a_runs_checkpoint_is_read_as_uncalibrated_weights(dataset, tmp_path, capsys):
    torch.manual_seed(0)
    network = KeypointNet(len(template("a10")[1]), (3, SIZE[1], SIZE[0]), width=4)
    checkpoint = tmp_path / "best.ckpt"
    torch.save({"state_dict": {f"model.{k}": v for k, v in network.state_dict().items()}},
               checkpoint)  # fmt: skip
    out = tmp_path / "p.parquet"
    args = ["--data", str(dataset), "--out", str(out), "--finish", "none"]
    assert estimate_main([*args, "--checkpoint", str(checkpoint)]) == 0
    assert len(read_predictions(out, "estimator").sample_ids) == 4
    assert estimate_main([*args, "--overwrite", "--checkpoint", str(tmp_path / "no.ckpt")]) == 2
    assert "--checkpoint" in capsys.readouterr().err
    assert estimate_main([*args, "--overwrite", "--checkpoint", str(checkpoint),
                          "--weights", str(checkpoint)]) == 2  # fmt: skip
    assert "not both" in capsys.readouterr().err


def test_bad_input_is_one_line_and_exit_2(dataset, weights, tmp_path, capsys):
    for args in (
        ["--left", str(tmp_path / "missing.png"), "--right", str(tmp_path / "missing.png"),
         "--weights", str(weights)],
        ["--data", str(dataset), "--out", str(tmp_path / "p.csv"), "--weights", str(weights)],
        ["--data", str(dataset), "--left", "x.png", "--out", str(tmp_path / "p.parquet")],
        ["--left", "a.png"],
    ):  # fmt: skip
        assert estimate_main(args) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1, args


def test_a_sequence_set_is_estimated_frame_by_frame_and_tracked(weights, tmp_path):
    root = with_x_range(write_fake_dataset(tmp_path / "seqs", kind="sequence", size=SIZE,
                                           splits={"train": 1, "val": 1, "test": 2}))  # fmt: skip
    out = tmp_path / "tracked.parquet"
    args = ["--sequence", str(root), "--out", str(out), "--weights", str(weights),
            "--finish", "none"]  # fmt: skip
    assert estimate_main(args) == 0
    assert pq.read_metadata(tmp_path / "tracked-frames.parquet").num_rows == 8  # 2 × 4 frames
    tracked = pq.read_table(out)
    assert tracked.num_rows == 2 and "fused" in tracked.column_names
