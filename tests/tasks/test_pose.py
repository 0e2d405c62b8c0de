"""6-DoF and uncertainty: the rotation maths, the heads, and a tiny fit through the CLI."""

import math

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from stereo_lightning import rotations
from stereo_lightning.data.datamodules import mirror_attitudes
from stereo_lightning.models import build_cnn
from stereo_lightning.models.pose import (
    PoseCNN,
    euler_to_matrix,
    gaussian_nll,
    geodesic_deg,
    matrix_to_euler,
    six_d_to_matrix,
)
from stereo_lightning.tasks.cli import main
from stereo_lightning.tasks.pose import pose_metrics
from stereo_lightning.testing import write_fake_dataset
from tests.tiny_fit import fit_config

SMALL = (64, 36)


def test_the_torch_convention_is_the_datasets():
    angles = torch.tensor([[10.0, -20.0, 30.0], [-170.0, 80.0, 5.0]])
    np.testing.assert_allclose(
        euler_to_matrix(angles).numpy(), rotations.euler_to_matrix(angles.numpy()), atol=1e-6
    )
    np.testing.assert_allclose(matrix_to_euler(euler_to_matrix(angles)).numpy(), angles,
                               atol=1e-4)  # fmt: skip


def test_six_d_gives_a_rotation_and_keeps_one_that_already_is():
    six = torch.randn(64, 6)
    matrix = six_d_to_matrix(six)
    identity = torch.eye(3).expand(64, 3, 3)
    torch.testing.assert_close(matrix @ matrix.transpose(1, 2), identity, atol=1e-5, rtol=0)
    assert torch.allclose(torch.linalg.det(matrix), torch.ones(64), atol=1e-5)
    rotation = euler_to_matrix(torch.tensor([[5.0, 6.0, -7.0]]))
    again = six_d_to_matrix(torch.cat([rotation[:, :, 0], rotation[:, :, 1]], dim=1))
    torch.testing.assert_close(again, rotation, atol=1e-6, rtol=0)


def test_an_allocentric_attitude_is_turned_by_the_line_of_sight_to_the_predicted_position():
    from stereo_lightning.models.pose import ray_rotation, six_d_to_matrix

    cnn = build_cnn("tiny", input_size=(3, 36, 64))
    model = PoseCNN(cnn, attitude=True, uncertainty=False, allocentric=True)
    assert model.architecture.endswith("+attitude@ray")
    # Seeded: an unseeded draw in float32 landed 2e-6 off once in a full suite run.
    images = torch.rand(3, 3, 36, 64, generator=torch.Generator().manual_seed(0))
    parts = model.split(model(images))
    relative, world = parts["relative_rotation"], parts["rotation"]
    ray = ray_rotation(parts["position"])
    torch.testing.assert_close(world, ray @ relative, atol=1e-5, rtol=0)
    # The ray frame takes the viewing axis onto the direction of the position.
    direction = torch.nn.functional.normalize(parts["position"], dim=1)
    torch.testing.assert_close(ray[:, :, 0], direction, atol=1e-5, rtol=0)
    # At the head's start (identity relative), a receiver off-axis looks turned by its ray.
    off_axis = torch.tensor([[15.0, 6.0, -3.0]])
    angle = geodesic_deg(ray_rotation(off_axis), torch.eye(3)[None])
    expected = math.degrees(math.acos(15.0 / math.sqrt(15.0**2 + 6.0**2 + 3.0**2)))  # 24.1°
    assert float(angle) == pytest.approx(expected, abs=1e-3)
    assert torch.allclose(six_d_to_matrix(torch.tensor([[1.0, 0, 0, 0, 1, 0]])), torch.eye(3))


def test_mirroring_an_attitude_is_m_r_m():
    angles = torch.tensor([[4.0, -3.0, 2.0]])
    m = torch.diag(torch.tensor([1.0, -1.0, 1.0]))
    mirrored = mirror_attitudes(angles, torch.tensor([True]))
    torch.testing.assert_close(euler_to_matrix(mirrored)[0], m @ euler_to_matrix(angles)[0] @ m)
    torch.testing.assert_close(mirror_attitudes(angles, torch.tensor([False])), angles)


def test_the_pose_cnn_keeps_the_thesis_cnn_and_starts_at_identity_and_the_spread():
    cnn = build_cnn("yolo")
    count = sum(p.numel() for p in cnn.parameters())
    model = PoseCNN(cnn, attitude=True, uncertainty=True)
    assert sum(p.numel() for p in model.cnn.parameters()) == count
    assert sum(p.numel() for p in model.parameters()) == count + 32 * 6 + 6 + 32 * 3 + 3
    assert model.architecture == "yolo@3x180x320+attitude+sigma"
    with torch.no_grad():
        parts = model.split(model(torch.rand(2, 3, 180, 320)))
        position = cnn(torch.rand(2, 3, 180, 320))
    assert parts["position"].shape == position.shape == (2, 3)
    torch.testing.assert_close(parts["rotation"], torch.eye(3).expand(2, 3, 3))
    torch.testing.assert_close(parts["log_sigma"], torch.zeros(2, 3))


def test_the_nll_is_the_gaussians_and_is_least_at_the_true_sigma():
    residual = torch.full((1000, 3), 0.5)
    value = gaussian_nll(residual, torch.full((1000, 3), math.log(0.5)))
    expected = math.log(0.5) + 0.5 + 0.5 * math.log(2 * math.pi)
    assert float(value) == pytest.approx(expected)
    scan = [float(gaussian_nll(residual, torch.full((1000, 3), math.log(s))))
            for s in (0.3, 0.5, 0.8)]  # fmt: skip
    assert scan[1] < scan[0] and scan[1] < scan[2]


def test_calibration_metrics_of_a_known_gaussian():
    generator = torch.Generator().manual_seed(0)
    sigma = torch.full((20000, 3), 0.2)
    error = torch.randn(20000, 3, generator=generator) * 0.2
    true = euler_to_matrix(torch.zeros(20000, 3))
    turned = euler_to_matrix(torch.tensor([[0.0, 0.0, 3.0]]).expand(20000, 3))
    metrics = pose_metrics({"position": error, "target": torch.zeros(20000, 3), "sigma": sigma,
                            "rotation": turned, "true_rotation": true})  # fmt: skip
    assert metrics["coverage_1sigma"] == pytest.approx(0.683, abs=0.01)
    assert metrics["coverage_2sigma"] == pytest.approx(0.954, abs=0.005)
    assert metrics["rotation_rmse_deg"] == pytest.approx(3.0, abs=1e-3)
    assert metrics["yaw_rmse_deg"] == pytest.approx(3.0, abs=1e-3)
    assert metrics["roll_rmse_deg"] == pytest.approx(0.0, abs=1e-3)
    assert float(geodesic_deg(turned[:1], true[:1])) == pytest.approx(3.0, abs=1e-3)


@pytest.fixture(scope="module")
def pose_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("pose")
    data = write_fake_dataset(base / "rot", name="rot", size=SMALL, attitude_noise_deg=5.0)
    return fit_config(base, {
        "model": {"class_path": "stereo_lightning.tasks.PoseRegressionTask",
                  "init_args": {"arch": "tiny", "input_size": list(SMALL), "lr": 0.01,
                                "attitude": True, "uncertainty": True, "allocentric": True,
                                "attitude_weight": 20.0}},
        "data": {"class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
                 "init_args": {"root": str(data), "batch_size": 4,
                               "mirror": True}},
        "trainer": {"max_epochs": 2, "enable_progress_bar": False, "log_every_n_steps": 1},
    }, "pose")  # fmt: skip


def test_a_pose_fit_logs_rotation_and_calibration_metrics(pose_run):
    logged = pose_run["cli"].trainer.callback_metrics
    for name in (
        "val_rmse",
        "val_rotation_rmse_deg",
        "val_yaw_rmse_deg",
        "val_coverage_1sigma",
        "val_coverage_2sigma",
        "val_nll",
        "train_loss_attitude",
        "train_loss_nll",
    ):
        assert name in logged, name
    assert 0.0 <= float(logged["val_coverage_1sigma"]) <= float(logged["val_coverage_2sigma"])
    assert 0.0 < float(logged["val_rotation_rmse_deg"]) < 30.0


def test_pose_predictions_carry_attitude_and_sigma(pose_run):
    output = pose_run["base"] / "pose.parquet"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(pose_run["base"])
        patch.setattr("sys.argv", ["stereo_lightning"])
        main(["predict", "--config", str(pose_run["config"]), "--ckpt_path",
              str(pose_run["ckpt"]), "--prediction_writer.output", str(output)])  # fmt: skip
    table = pq.read_table(output).to_pydict()
    for column in (
        "roll_pred",
        "pitch_pred",
        "yaw_pred",
        "roll_true",
        "yaw_true",
        "sigma_x_m",
        "sigma_y_m",
        "sigma_z_m",
    ):
        assert column in table and len(table[column]) == 4, column
    assert all(s > 0 for s in table["sigma_x_m"])
    assert any(abs(r) > 0.1 for r in table["roll_true"])  # the fake set's attitudes


def test_a_pose_checkpoint_is_refused_by_the_position_task(pose_run, capsys):
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(pose_run["base"])
        patch.setattr("sys.argv", ["stereo_lightning"])
        with pytest.raises(SystemExit) as exit_info:
            main(["test", "--config", str(pose_run["config"]),
                  "--model.class_path", "stereo_lightning.tasks.PositionRegressionTask",
                  "--ckpt_path", str(pose_run["ckpt"])])  # fmt: skip
    assert exit_info.value.code == 2
    assert "tiny@3x36x64+attitude@ray+sigma" in capsys.readouterr().err


def test_the_pair_predictor_and_onnx_give_the_pose_models_outputs(pose_run, tmp_path):
    import onnxruntime

    from stereo_lightning.inference.export import export_and_check, with_inference_cnn
    from stereo_lightning.inference.pair import PairPredictor
    from stereo_lightning.models.preprocessing import network_input
    from stereo_lightning.models.registry import load_model

    model = load_model(pose_run["ckpt"])
    assert isinstance(model, PoseCNN) and model.architecture.endswith("+attitude@ray+sigma")
    assert model.allocentric
    rng = np.random.default_rng(0)
    left, right = (rng.integers(0, 255, (36, 64, 3), dtype=np.uint8) for _ in range(2))
    image = torch.from_numpy(network_input(left, right, 36, 64))[None]
    with torch.no_grad():
        parts = model.split(model(image))
    live = PairPredictor(model)(left, right)  # fp32 here (tests run at fp32)
    np.testing.assert_allclose(live["position"], parts["position"][0], atol=1e-5)
    np.testing.assert_allclose(live["attitude_deg"], matrix_to_euler(parts["rotation"])[0],
                               atol=1e-4)  # fmt: skip
    np.testing.assert_allclose(live["sigma_m"], model.sigma_metres(parts["log_sigma"])[0],
                               rtol=1e-5)  # fmt: skip
    assert export_and_check(with_inference_cnn(model), tmp_path / "pose.onnx") < 1e-4
    session = onnxruntime.InferenceSession(str(tmp_path / "pose.onnx"))
    assert [o.name for o in session.get_outputs()] == ["position", "rotation", "sigma_m"]
    position, rotation, sigma = session.run(None, {"difference_images": image.numpy()})
    np.testing.assert_allclose(position[0], live["position"], atol=1e-4)
    np.testing.assert_allclose(sigma[0], live["sigma_m"], rtol=1e-4)
    assert rotation.shape == (1, 3, 3)
    onnx_attitude = matrix_to_euler(torch.from_numpy(rotation))[0].numpy()
    np.testing.assert_allclose(onnx_attitude, live["attitude_deg"], atol=1e-3)


@pytest.fixture(scope="module")
def pose_sequence_run(pose_run, tmp_path_factory):
    """A CNN-LSTM transferred from the pose CNN, with σ on its LSTM states."""
    base = tmp_path_factory.mktemp("pose-seq")
    data = write_fake_dataset(
        base / "seqs",
        name="seqs",
        kind="sequence",
        size=SMALL,
        splits={"train": 4, "val": 2, "test": 2},
        attitude_noise_deg=5.0,
    )
    run = fit_config(base, {
        "model": {"class_path": "stereo_lightning.tasks.PoseSequenceRegressionTask",
                  "init_args": {"cnn_arch": "tiny", "variant": "transfer-train",
                                "cnn_checkpoint": str(pose_run["ckpt"]), "hidden": 16,
                                "input_size": list(SMALL), "uncertainty": True}},
        "data": {"class_path": "stereo_lightning.data.datamodules.StereoSequenceDataModule",
                 "init_args": {"root": str(data), "batch_size": 2}},
        "trainer": {"max_epochs": 1, "enable_progress_bar": False, "log_every_n_steps": 1},
    }, "seq")  # fmt: skip
    return {**run, "data": data}


def test_a_pose_cnn_lstm_logs_attitude_and_sigma_and_streams_them_like_the_batch_model(
    pose_sequence_run, tmp_path
):
    from stereo_lightning.inference.export import export_and_check
    from stereo_lightning.inference.streaming import StreamingCNNLSTM
    from stereo_lightning.models.cnn_lstm import CNNLSTM
    from stereo_lightning.models.registry import load_model

    logged = pose_sequence_run["cli"].trainer.callback_metrics
    assert "val_rotation_rmse_deg" in logged and "val_coverage_1sigma" in logged
    model = load_model(pose_sequence_run["ckpt"])
    assert isinstance(model, CNNLSTM) and model.attitude and model.uncertainty
    assert model.architecture.endswith("+sigma")
    frames = torch.rand(1, 4, 3, 36, 64)
    with torch.no_grad():
        parts = model.split(model(frames))
    stream = StreamingCNNLSTM(model, precision="fp32", cnn_precision="fp32")
    for frame in frames[0, :-1]:
        assert stream.push(frame) is None
    answer = stream.push(frames[0, -1])
    np.testing.assert_allclose(answer["position"], parts["position"][0], atol=1e-5)
    np.testing.assert_allclose(answer["attitude_deg"], matrix_to_euler(parts["rotation"])[0],
                               atol=1e-3)  # fmt: skip
    np.testing.assert_allclose(answer["sigma_m"], model.sigma_metres(parts["log_sigma"])[0],
                               rtol=1e-4)  # fmt: skip
    assert export_and_check(model, tmp_path / "seq.onnx") < 1e-4


def test_streamed_pose_predictions_carry_attitude_and_sigma_columns(pose_sequence_run, tmp_path):
    from stereo_lightning.inference.stream_predict import main as stream_main

    out = tmp_path / "stream.parquet"
    assert stream_main([str(pose_sequence_run["ckpt"]), "--data", str(pose_sequence_run["data"]),
                        "--out", str(out), "--precision", "fp32"]) == 0  # fmt: skip
    table = pq.read_table(out).to_pydict()
    for column in ("roll_pred", "yaw_true", "sigma_x_m", "sigma_z_m"):
        assert len(table[column]) == 2, column
