"""Tasks through the Python API: learning, checkpoints, architecture checks, freezing."""

import numpy as np
import pytest
import torch
from lightning.pytorch import Trainer
from lightning.pytorch.callbacks import ModelCheckpoint

from stereo_lightning.data.datamodules import StereoPairDataModule, StereoSequenceDataModule
from stereo_lightning.models import build_cnn, load_model
from stereo_lightning.models.errors import ArchitectureMismatch, InputSizeMismatch, ModelError
from stereo_lightning.tasks import PositionRegressionTask, SequenceRegressionTask
from stereo_lightning.tasks.callbacks import EpochEarlyStopping
from stereo_lightning.testing import write_fake_dataset

SIZE = (64, 36)


@pytest.fixture(autouse=True)
def one_thread():
    # Two OpenMP threads on a shared 2-core machine are many times slower than one.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    root = tmp_path_factory.mktemp("d") / "pairs"
    return write_fake_dataset(root, name="pairs", splits={"train": 8, "val": 4}, size=SIZE)


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    root = tmp_path_factory.mktemp("d") / "seqs"
    return write_fake_dataset(root, name="seqs", kind="sequence", size=SIZE)


def _trainer(tmp_path, **kwargs):
    defaults = {
        "logger": False,
        "enable_checkpointing": False,
        "enable_progress_bar": False,
        "enable_model_summary": False,
        "num_sanity_val_steps": 0,
        "default_root_dir": tmp_path,
    }
    return Trainer(**{**defaults, **kwargs})


def _tiny(**kwargs):
    return PositionRegressionTask(
        arch="tiny", input_size=SIZE, lr=0.01, plot_residuals=False, **kwargs
    )


def _predictions(task, datamodule):
    task.eval()
    with torch.no_grad():
        batch = datamodule.on_after_batch_transfer(next(iter(datamodule.val_dataloader())), 0)
        return task(batch["image"]).numpy()


def _mean_predictor_rmse(labels) -> float:
    """The RMSE of always answering the labels' mean: what a model that learned nothing gets."""
    return float(np.sqrt(((labels - labels.mean(0)) ** 2).sum(1).mean()))


def test_tiny_cnn_overfits_a_few_samples(pairs, tmp_path):
    torch.manual_seed(0)
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4, val_split="train")
    task = _tiny()
    before = _trainer(tmp_path).validate(task, datamodule, verbose=False)[0]["val_rmse"]
    trainer = _trainer(tmp_path, max_epochs=40, check_val_every_n_epoch=1000)
    trainer.fit(task, datamodule)
    after = trainer.validate(task, datamodule, verbose=False)[0]["val_rmse"]
    mean_predictor = _mean_predictor_rmse(datamodule.datasets["train"].labels)
    assert after < before / 10, (before, after)
    assert after < mean_predictor / 4, (mean_predictor, after)


def test_tiny_cnn_learns_at_the_demo_learning_rate(pairs, tmp_path):
    # Adam at lr 1e-3 moves each weight ~1e-3 a step: without target standardisation the
    # output (~0 at init) crawls toward targets of ~16 m and stays worse than the mean.
    torch.manual_seed(0)
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4, val_split="train")
    task = PositionRegressionTask(arch="tiny", input_size=SIZE, lr=1e-3, plot_residuals=False)
    trainer = _trainer(tmp_path, max_epochs=30, check_val_every_n_epoch=1000)
    trainer.fit(task, datamodule)
    after = trainer.validate(task, datamodule, verbose=False)[0]["val_rmse"]
    mean_predictor = _mean_predictor_rmse(datamodule.datasets["train"].labels)
    assert after < mean_predictor / 2, (mean_predictor, after)


def test_targets_are_standardised_with_the_train_split_and_outputs_stay_in_metres(pairs, tmp_path):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4)
    task = _tiny()
    assert task.target_scaling.is_identity
    _trainer(tmp_path, fast_dev_run=1).fit(task, datamodule)
    train = datamodule.datasets["train"].labels
    val = datamodule.datasets["val"].labels
    scaling = task.model.output_scaling  # inside the network: every consumer gets metres
    np.testing.assert_allclose(scaling.mean.numpy(), train.mean(0), rtol=1e-5)
    np.testing.assert_allclose(scaling.std.numpy(), train.std(0), rtol=1e-5)
    assert not np.allclose(scaling.mean.numpy(), val.mean(0), rtol=1e-3)
    # A barely trained network predicts about the train mean, in metres.
    predicted = _predictions(task, datamodule)
    assert np.all(np.abs(predicted - train.mean(0)) < 3 * train.std(0)), predicted
    # The statistics are buffers: no parameter more, and never re-set by a later fit.
    assert all("output_scaling" not in name for name, _ in task.named_parameters())
    other = write_fake_dataset(tmp_path / "other", name="other", splits={"train": 4, "val": 2})
    _trainer(tmp_path, fast_dev_run=1).fit(task, StereoPairDataModule(str(other), size=SIZE))
    np.testing.assert_allclose(scaling.mean.numpy(), train.mean(0), rtol=1e-5)


def test_checkpoints_from_before_the_scaling_load_as_metres(pairs, tmp_path):
    path, task = _cnn_checkpoint(tmp_path / "cnn.ckpt")
    stored = torch.load(path, weights_only=False)
    stored["state_dict"] = {
        k: v for k, v in stored["state_dict"].items() if "output_scaling" not in k
    }
    torch.save(stored, path)
    reloaded = PositionRegressionTask.load_from_checkpoint(path)
    assert reloaded.target_scaling.is_identity
    network = load_model(path)
    assert network.output_scaling.is_identity
    images = torch.rand(2, 3, SIZE[1], SIZE[0])
    with torch.no_grad():
        torch.testing.assert_close(network(images), task.eval()(images))


def test_checkpoint_reloads_to_the_same_predictions_and_architecture(pairs, tmp_path):
    datamodule = StereoPairDataModule(str(pairs), size=SIZE, batch_size=4)
    task = _tiny()
    checkpoint = ModelCheckpoint(dirpath=tmp_path, filename="tiny", monitor="val_rmse")
    trainer = _trainer(tmp_path, max_epochs=2, enable_checkpointing=True, callbacks=[checkpoint])
    trainer.fit(task, datamodule)
    path = tmp_path / "tiny.ckpt"
    stored = torch.load(path, weights_only=False)
    assert stored["hyper_parameters"]["arch"] == "tiny"
    reloaded = PositionRegressionTask.load_from_checkpoint(path)
    torch.testing.assert_close(reloaded.target_scaling.std, task.target_scaling.std)
    assert not reloaded.target_scaling.is_identity
    np.testing.assert_array_equal(
        _predictions(reloaded, datamodule), _predictions(task, datamodule)
    )

    with pytest.raises(
        ArchitectureMismatch, match="holds tiny@3x36x64, this model is tiny@1x36x64"
    ):
        PositionRegressionTask.load_from_checkpoint(path, in_channels=1)


def _cnn_checkpoint(path, arch="tiny", size=SIZE):
    task = PositionRegressionTask(arch=arch, input_size=size)
    trainer = _trainer(path.parent, max_epochs=0)
    trainer.strategy.connect(task)
    trainer.save_checkpoint(path)
    return path, task


def test_transfer_starts_from_the_cnn_checkpoint_and_static_freezes_it(sequences, tmp_path):
    path, cnn_task = _cnn_checkpoint(tmp_path / "cnn.ckpt")
    task = SequenceRegressionTask(
        cnn_arch="tiny", variant="transfer-static", cnn_checkpoint=str(path), input_size=SIZE,
        hidden=8, lr=0.01,
    )  # fmt: skip
    for name, tensor in cnn_task.model.state_dict().items():
        if isinstance(tensor, torch.Tensor):
            torch.testing.assert_close(task.model.cnn.state_dict()[name], tensor)
    frozen = {k: v.clone() for k, v in task.model.cnn.state_dict().items() if "weight" in k}
    datamodule = StereoSequenceDataModule(str(sequences), size=SIZE, batch_size=3)
    _trainer(tmp_path, max_epochs=1, limit_val_batches=0).fit(task, datamodule)
    for name, tensor in frozen.items():
        torch.testing.assert_close(task.model.cnn.state_dict()[name], tensor)
    head = task.model.head.axes["x"].readout.weight
    assert head.requires_grad and not next(task.model.cnn.parameters()).requires_grad


def test_transfer_keeps_the_cnns_scaling_and_standardises_the_head_on_the_sequences(
    sequences, tmp_path
):
    cnn_task = PositionRegressionTask(arch="tiny", input_size=SIZE)
    cnn_task.target_scaling.set_statistics([16.0, 0.2, 1.1], [2.4, 6.2, 4.9])
    trainer = _trainer(tmp_path, max_epochs=0)
    trainer.strategy.connect(cnn_task)
    trainer.save_checkpoint(tmp_path / "cnn.ckpt")
    task = SequenceRegressionTask(
        cnn_arch="tiny", variant="transfer-train", cnn_checkpoint=str(tmp_path / "cnn.ckpt"),
        input_size=SIZE, hidden=8,
    )  # fmt: skip
    datamodule = StereoSequenceDataModule(str(sequences), size=SIZE, batch_size=3)
    _trainer(tmp_path, fast_dev_run=1).fit(task, datamodule)
    # The CNN still hands the head metres, as it did in its own task...
    torch.testing.assert_close(task.model.cnn.output_scaling.std, cnn_task.target_scaling.std)
    torch.testing.assert_close(task.model.cnn.output_scaling.mean, cnn_task.target_scaling.mean)
    # ... and the head regresses the sequences' own standardised targets.
    labels = datamodule.datasets["train"].labels
    np.testing.assert_allclose(task.target_scaling.mean.numpy(), labels.mean(0), rtol=1e-5)
    np.testing.assert_allclose(task.target_scaling.std.numpy(), labels.std(0), rtol=1e-5)
    assert task.target_scaling is task.model.head.output_scaling


def test_transfer_refuses_a_cnn_checkpoint_of_another_size_or_architecture(tmp_path):
    path, _ = _cnn_checkpoint(tmp_path / "cnn.ckpt")
    with pytest.raises(ArchitectureMismatch) as error:
        SequenceRegressionTask(
            cnn_arch="tiny", variant="transfer-train", cnn_checkpoint=str(path),
            input_size=(32, 18), hidden=8,
        )  # fmt: skip
    assert "tiny@3x36x64" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(ArchitectureMismatch):
        SequenceRegressionTask(
            cnn_arch="yolo", variant="transfer-train", cnn_checkpoint=str(path), hidden=8
        )
    with pytest.raises(ModelError, match=r"set model\.init_args\.cnn_checkpoint"):
        SequenceRegressionTask(cnn_arch="tiny", variant="transfer-train", input_size=SIZE)


def test_data_of_another_size_than_the_model_is_refused_at_setup(pairs, tmp_path):
    datamodule = StereoPairDataModule(str(pairs), size=(32, 18), batch_size=4)
    with pytest.raises(InputSizeMismatch, match="data gives 3x18x32 samples"):
        _trainer(tmp_path, max_epochs=1).fit(_tiny(), datamodule)


@pytest.mark.parametrize(
    ("every_n_epochs", "val_check_interval", "expected_checks"),
    [(1, 1.0, 20), (2, 1.0, 10), (3, 1.0, 7), (1, 0.25, 80)],
)
def test_early_stopping_patience_counts_epochs(
    tmp_path, every_n_epochs, val_check_interval, expected_checks
):
    callback = EpochEarlyStopping(patience_epochs=20)
    trainer = _trainer(
        tmp_path, check_val_every_n_epoch=every_n_epochs, val_check_interval=val_check_interval
    )
    callback.setup(trainer, _tiny(), "fit")
    assert callback.patience == expected_checks


def test_the_transferred_cnn_gets_its_own_learning_rate():
    task = SequenceRegressionTask(
        cnn_arch="tiny", variant="full-train", input_size=SIZE, hidden=8, lr=0.01,
        cnn_lr_factor=0.1,
    )  # fmt: skip
    head_group, cnn_group = task.configure_optimizers().param_groups
    assert head_group["lr"] == 0.01 and cnn_group["lr"] == pytest.approx(0.001)
    head_ids = {id(p) for p in task.model.head.parameters()}
    assert {id(p) for p in head_group["params"]} == head_ids
    assert {id(p) for p in cnn_group["params"]} == {id(p) for p in task.model.cnn.parameters()}
    with pytest.raises(ModelError, match=r"cnn_lr_factor must be in \(0, 1\], got 0"):
        SequenceRegressionTask(cnn_arch="tiny", variant="full-train", input_size=SIZE,
                               hidden=8, cnn_lr_factor=0)  # fmt: skip


def test_a_frozen_cnn_is_left_out_of_the_optimiser(tmp_path, pairs):
    path = tmp_path / "cnn.ckpt"
    cnn = build_cnn("tiny")
    torch.save({"state_dict": {f"model.{k}": v for k, v in cnn.state_dict().items()}}, path)
    task = SequenceRegressionTask(
        cnn_arch="tiny", variant="transfer-static", cnn_checkpoint=str(path), input_size=SIZE,
        hidden=8,
    )  # fmt: skip
    (group,) = task.configure_optimizers().param_groups
    assert {id(p) for p in group["params"]} == {id(p) for p in task.model.head.parameters()}


@pytest.mark.parametrize(("warmup_epochs", "cnn_moves"), [(1, False), (0, True)])
def test_the_transferred_cnn_stays_frozen_through_its_warmup(
    sequences, tmp_path, warmup_epochs, cnn_moves
):
    path = tmp_path / "cnn.ckpt"
    cnn = build_cnn("tiny")
    torch.save({"state_dict": {f"model.{k}": v for k, v in cnn.state_dict().items()}}, path)
    task = SequenceRegressionTask(
        cnn_arch="tiny", variant="transfer-train", cnn_checkpoint=str(path), input_size=SIZE,
        hidden=8, cnn_warmup_epochs=warmup_epochs, plot_residuals=False,
    )  # fmt: skip
    before_cnn = [p.detach().clone() for p in task.model.cnn.parameters()]
    before_head = [p.detach().clone() for p in task.model.head.parameters()]
    datamodule = StereoSequenceDataModule(str(sequences), size=SIZE, batch_size=3)
    _trainer(tmp_path, max_epochs=1, limit_val_batches=0).fit(task, datamodule)
    assert _changed(before_head, task.model.head.parameters())
    assert _changed(before_cnn, task.model.cnn.parameters()) is cnn_moves


def _changed(before, parameters) -> bool:
    return any(not torch.equal(a, b) for a, b in zip(before, parameters, strict=True))
