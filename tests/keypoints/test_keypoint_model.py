"""The key-point network, its heat maps, and a tiny fit through the training CLI."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from PIL import Image

from stereo_lightning.keypoints.heatmaps import decode, heatmap_targets
from stereo_lightning.models.keypoint import STRIDE
from stereo_lightning.testing import write_fake_dataset
from tests.tiny_fit import fit_config

SMALL = (64, 36)


def test_targets_decode_back_to_the_exact_pixels():
    pixels = torch.tensor([[[10.3, 7.9], [41.0, 20.2], [2.2, 30.6]]], dtype=torch.float64)
    visible = torch.tensor([[True, True, False]])
    heat, offsets, peaks, on_grid = heatmap_targets(pixels, visible, (9, 16), STRIDE)
    assert on_grid.tolist() == [[True, True, False]] and heat[0, 2].max() == 0
    assert (
        heat[0, 0].max() == 1.0
        and heat[0, 0].flatten().argmax() == peaks[0, 0, 0] * 16 + peaks[0, 0, 1]
    )
    # Perfect logits: the target as a probability, the exact offsets everywhere.
    logits = torch.logit(heat.clamp(1e-6, 1 - 1e-6))
    offset_maps = offsets[..., None, None].expand(1, 3, 2, 9, 16).reshape(1, 6, 9, 16)
    decoded, confidence, sigma = decode(logits, offset_maps, STRIDE)
    np.testing.assert_allclose(decoded[0, :2].numpy(), pixels[0, :2].numpy(), atol=1e-5)
    assert (confidence[0, :2] > 0.99).all() and (sigma[0, :2] < 4.0).all()


def test_the_network_shares_its_weights_between_the_two_images():
    from stereo_lightning.tasks.keypoint import KeypointTask

    task = KeypointTask(input_size=SMALL, width=4).eval()  # batch norm's running statistics
    left, right = torch.rand(2, 3, 36, 64), torch.rand(2, 3, 36, 64)
    heat, _ = task(torch.cat([left, right], dim=1))
    alone, _ = task.model(right)
    torch.testing.assert_close(heat[2:], alone)
    assert heat.shape == (4, 13, 9, 16)
    assert sum(p.numel() for p in task.model.parameters()) < 60_000


@pytest.fixture(scope="module")
def keypoint_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("keypoints")
    data = write_fake_dataset(base / "pairs", name="pairs", size=SMALL, attitude_noise_deg=5.0)
    run = fit_config(base, {
        "model": {"class_path": "stereo_lightning.tasks.KeypointTask",
                  "init_args": {"input_size": list(SMALL), "width": 4, "lr": 0.01}},
        "data": {"class_path": "stereo_lightning.data.keypoint_data.KeypointPairDataModule",
                 "init_args": {"root": str(data), "batch_size": 4}},
        "trainer": {"max_epochs": 2, "enable_progress_bar": False, "log_every_n_steps": 1},
    })  # fmt: skip
    return {**run, "data": data}


def test_a_fit_logs_the_estimators_metres_and_predicts_pose_and_sigma(keypoint_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from stereo_lightning.tasks.cli import main

    run_dir = keypoint_run["run_dir"]
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    assert len(events.Scalars("val_rmse")) == 2 and "train_loss_epoch" in events.Tags()["scalars"]
    assert next((run_dir / "checkpoints").glob("best_epoch*.ckpt"))
    out = keypoint_run["base"] / "predictions.parquet"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(keypoint_run["base"])
        patch.setattr("sys.argv", ["stereo_lightning"])
        main(["predict", "--config", str(run_dir / "config.yaml"),
              "--ckpt_path", str(keypoint_run["ckpt"]), "--trainer.logger", "false",
              "--prediction_writer.output", str(out)])  # fmt: skip
    table = pq.read_table(out)
    assert {"sigma_x_m", "roll_pred", "x_pred", "low_confidence"} <= set(table.column_names)
    assert table.num_rows == 4 and np.isfinite(table["x_pred"].to_numpy()).all()
    # A pair fitted from nothing has a wide σ, not an infinite one: evaluate reads the file.
    assert np.isfinite(table["sigma_x_m"].to_numpy()).all()
    saved = json.dumps(table.schema.names)
    assert "yaw_true" in saved
    # The file says which geometry answered; one of an older geometry is predicted again.
    from stereo_lightning.keypoints.geometry import GEOMETRY_METADATA_KEY, GEOMETRY_VERSION
    from stereo_lightning.pipelines.steps import predictions_current

    assert table.schema.metadata[GEOMETRY_METADATA_KEY.encode()] == GEOMETRY_VERSION.encode()
    assert predictions_current(out, keypoint_run["ckpt"])
    older = keypoint_run["base"] / "older.parquet"
    pq.write_table(table.replace_schema_metadata({GEOMETRY_METADATA_KEY: "1"}), older)
    assert not predictions_current(older, keypoint_run["ckpt"])
    assert not predictions_current(keypoint_run["base"] / "absent.parquet", keypoint_run["ckpt"])


def test_the_consensus_sweep_fits_one_network_pass_every_way(keypoint_run, capsys):
    from tests.helpers import load_script

    sweep = load_script("scripts/keypoint_consensus_sweep.py")
    args = ["--ckpt", str(keypoint_run["ckpt"]), "--data", str(keypoint_run["data"])]
    assert sweep.main([*args, "--split", "test", "--sigmas", "2", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].strip() for line in lines[1:]] == [
        "no consensus",
        "consensus at 2 σ",
        "consensus at 3 σ",
    ]
    assert sweep.main([*args, "--split", "nowhere"]) == 2
    assert "split 'nowhere' is empty or absent" in capsys.readouterr().err


def test_the_one_image_sweep_fits_one_network_pass_under_each_rule(keypoint_run, capsys):
    from tests.helpers import load_script

    sweep = load_script("scripts/keypoint_one_image_sweep.py")
    args = ["--ckpt", str(keypoint_run["ckpt"]), "--data", str(keypoint_run["data"])]
    assert sweep.main([*args, "--split", "test", "--rules", "5:1.5", "1:0.01"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].strip() for line in lines[1:]] == [
        "stereo fit alone",
        "one image at 5 more or σ × 1.5",
        "one image at 1 more or σ × 0.01",
    ]
    assert lines[1].endswith("one image answered 0")
    for bad, why in (("5", "give MORE:FACTOR"), ("0:1.5", "MORE must be 1 or more")):
        assert sweep.main([*args, "--rules", bad]) == 2
        assert why in capsys.readouterr().err


def test_predictions_told_the_true_rig_triangulate_through_each_pairs_drift(keypoint_run, tmp_path):
    """``--data.init_args.rig true``: each pair's recorded calibration error is the rig the
    key points are triangulated through; ``nominal`` ignores it; anything else is refused."""
    import pyarrow as pa

    from stereo_lightning.data.cache import DataError
    from stereo_lightning.data.keypoint_data import KeypointPairDataModule
    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.tasks.cli import main
    from stereo_lightning.testing import write_manifest

    data = keypoint_run["data"]
    table = read_manifest(data)
    index = table.schema.get_field_index("right_yaw_error_deg")
    drifted = table.set_column(index, "right_yaw_error_deg",
                               pa.array([0.4] * table.num_rows, pa.float64()))  # fmt: skip
    write_manifest(data, drifted.cast(table.schema))
    try:
        ids = table["sample_id"].to_pylist()[:2]
        (rig,) = set(KeypointPairDataModule(str(data), rig="true").pair_rigs(ids))
        assert rig.right_error.yaw_deg == pytest.approx(0.4)
        assert KeypointPairDataModule(str(data)).pair_rigs(ids) is None
        with pytest.raises(DataError, match="rig must be one of nominal, true"):
            KeypointPairDataModule(str(data), rig="drifted")
        found = {}
        for told in ("nominal", "true"):
            out = tmp_path / f"{told}.parquet"
            with pytest.MonkeyPatch.context() as patch:
                patch.chdir(keypoint_run["base"])
                patch.setattr("sys.argv", ["stereo_lightning"])
                main(["predict", "--config", str(keypoint_run["run_dir"] / "config.yaml"),
                      "--ckpt_path", str(keypoint_run["ckpt"]), "--trainer.logger", "false",
                      "--data.init_args.rig", told,
                      "--prediction_writer.output", str(out)])  # fmt: skip
            found[told] = pq.read_table(out)["x_pred"].to_numpy()
        fitted = found["nominal"] != 16.0  # pairs the untrained network found a pose for
        assert fitted.any()
        assert not np.allclose(found["nominal"][fitted], found["true"][fitted])
    finally:
        write_manifest(data, table)  # the module's other tests see the clean manifest


def test_the_live_predictor_and_onnx_give_the_trained_tasks_own_answer(keypoint_run, tmp_path):
    """The checkpoint rebuilt from its tag, run on one test pair as a deployed system would
    (torch, then the exported ONNX graph), gives what the task's predict gave for it."""
    import onnxruntime

    from stereo_lightning.dataset import Dataset
    from stereo_lightning.inference.export import export_and_check
    from stereo_lightning.inference.pair import KeypointPairPredictor, OnnxKeypointRunner
    from stereo_lightning.models.keypoint import KeypointNet
    from stereo_lightning.models.registry import load_model
    from stereo_lightning.tasks.keypoint import KeypointTask

    data, ckpt = keypoint_run["data"], keypoint_run["ckpt"]
    network = load_model(ckpt)
    assert isinstance(network, KeypointNet) and network.architecture.startswith("keypoint-fpn")
    dataset = Dataset(data)
    row = next(r for r in dataset.manifest().to_pylist() if r["split"] == "test")
    left, right = (
        np.asarray(Image.open(data / row[k]).convert("RGB")) for k in ("left_path", "right_path")
    )
    predictor = KeypointPairPredictor(network, dataset.rig(), "a10")
    live = predictor(left, right)

    task = KeypointTask.load_from_checkpoint(ckpt, weights_only=True).eval()
    task._geometry = predictor.geometry
    pair = np.concatenate(
        [np.asarray(i, dtype=np.float32).transpose(2, 0, 1) / 255 for i in (left, right)]
    )
    with torch.no_grad():
        expected = task.estimate(*task(torch.from_numpy(pair)[None]))
    np.testing.assert_allclose(live["position"], expected["position"][0], atol=1e-5)
    np.testing.assert_allclose(live["sigma_m"], expected["sigma"][0], atol=1e-5)

    onnx_path = tmp_path / "keypoints.onnx"
    assert export_and_check(network, onnx_path) <= 1e-4
    session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    assert [o.name for o in session.get_outputs()] == ["heat_logits", "offsets"]

    served = KeypointPairPredictor(
        network, dataset.rig(), "a10", run_network=OnnxKeypointRunner(onnx_path, threads=1)
    )
    np.testing.assert_allclose(served(left, right)["position"], live["position"], atol=1e-3)
    with pytest.raises(ValueError, match="the rig"):
        predictor(left[:-2], right[:-2])


def test_the_learning_rate_falls_on_a_validation_plateau_and_bad_settings_are_refused():
    from stereo_lightning.models.errors import ModelError
    from stereo_lightning.tasks.keypoint import KeypointTask

    found = KeypointTask(input_size=SMALL, width=4, lr_patience_epochs=2).configure_optimizers()
    plateau = found["lr_scheduler"]["scheduler"]
    assert isinstance(plateau, torch.optim.lr_scheduler.ReduceLROnPlateau)
    assert found["lr_scheduler"]["monitor"] == "val_rmse" and plateau.patience == 2
    constant = KeypointTask(input_size=SMALL, width=4, lr_patience_epochs=0)
    assert isinstance(constant.configure_optimizers(), torch.optim.Adam)
    with pytest.raises(ModelError, match="lr_factor"):
        KeypointTask(input_size=SMALL, width=4, lr_factor=1.5)


def test_a_model_of_several_families_trains_on_a_mixed_set_and_one_family_is_refused(
    tmp_path, capsys
):
    """family: [a10, fighter] on a set whose pairs alternate between them: each batch says
    each pair's family, the fit runs and predicts; a model given one family refuses the set."""
    import pyarrow as pa

    from stereo_lightning.data.keypoint_data import KeypointPairDataModule
    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.testing import write_manifest

    data = write_fake_dataset(tmp_path / "mixed", name="mixed", size=SMALL, attitude_noise_deg=5.0)
    table = read_manifest(data)
    names = ["a10" if i % 2 else "fighter" for i in range(table.num_rows)]
    index = table.schema.get_field_index("receiver_family")
    write_manifest(data, table.set_column(index, "receiver_family", pa.array(names, pa.string())))
    module = KeypointPairDataModule(str(data), batch_size=4)
    assert module.families() == ["a10", "fighter"]
    module.setup("fit")
    batch = next(iter(module.val_dataloader()))
    assert set(batch["family_index"].tolist()) <= {0, 1}

    config = {
        "model": {"class_path": "stereo_lightning.tasks.KeypointTask",
                  "init_args": {"input_size": list(SMALL), "width": 4, "lr": 0.01,
                                "family": ["a10", "fighter"]}},
        "data": {"class_path": "stereo_lightning.data.keypoint_data.KeypointPairDataModule",
                 "init_args": {"root": str(data), "batch_size": 4}},
        "trainer": {"max_epochs": 1, "enable_progress_bar": False},
    }  # fmt: skip
    run = fit_config(tmp_path, config, name="mixed")
    assert next((run["run_dir"] / "checkpoints").glob("best_epoch*.ckpt"))
    config["model"]["init_args"]["family"] = "a10"
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        fit_config(tmp_path, config, name="one-family")
    assert stop.value.code == 2
    assert "error: the dataset holds receiver family fighter the model was not given" in (
        capsys.readouterr().err
    )


def test_estimator_weights_from_a_run_answer_as_its_checkpoint_does(keypoint_run, tmp_path):
    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator import Estimator
    from stereo_lightning.estimator.weights import EstimatorWeights, state_from_checkpoint
    from stereo_lightning.inference.pair import KeypointPairPredictor
    from stereo_lightning.models.registry import load_model

    data, ckpt = keypoint_run["data"], keypoint_run["ckpt"]
    dataset = Dataset(data)
    path = EstimatorWeights(state_from_checkpoint(ckpt), {"card": dataset.card()}).save(
        tmp_path / "w.npz"
    )
    row = next(r for r in dataset.manifest().to_pylist() if r["split"] == "test")
    left, right = (
        np.asarray(Image.open(data / row[k]).convert("RGB")) for k in ("left_path", "right_path")
    )
    shipped = Estimator.load(path, finish="none").estimate(left, right)
    direct = KeypointPairPredictor(load_model(ckpt), dataset.rig(), "a10")(left, right)
    np.testing.assert_allclose(shipped["position"], direct["position"], atol=1e-6)
    assert not shipped["sigma_calibrated"]  # no temperature was given: σ as the network says
