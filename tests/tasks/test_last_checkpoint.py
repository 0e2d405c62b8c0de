"""``last.ckpt`` after every epoch, improving or not: a fit killed after epochs that did not
improve resumes after them, with the early-stopping count they left."""

import pytest
import torch
from lightning.pytorch import Callback, Trainer

from stereo_lightning.data.datamodules import StereoPairDataModule
from stereo_lightning.tasks import PositionRegressionTask
from stereo_lightning.tasks.callbacks import AtomicModelCheckpoint, EpochEarlyStopping
from stereo_lightning.testing import write_fake_dataset

SIZE = (64, 36)


class WorseningValidation(Callback):
    """Makes every epoch after the first a non-improving one: val_rmse 1, 2, 3, … Set at the
    end of the training epoch, just before the checkpoint and early-stopping callbacks read
    it (a read of ``callback_metrics`` during validation refreshes it from the real ones)."""

    def on_train_epoch_end(self, trainer, pl_module):
        trainer.callback_metrics["val_rmse"] = torch.tensor(1.0 + trainer.current_epoch)


def _fit(tmp_path, datamodule, max_epochs, ckpt_path=None):
    checkpoint = AtomicModelCheckpoint(
        dirpath=tmp_path / "checkpoints", monitor="val_rmse", save_last=True,
        filename="best_epoch{epoch:03d}", auto_insert_metric_name=False,
    )  # fmt: skip
    stopping = EpochEarlyStopping(patience_epochs=5)
    trainer = Trainer(
        max_epochs=max_epochs, logger=False, enable_progress_bar=False,
        enable_model_summary=False, num_sanity_val_steps=0, default_root_dir=tmp_path,
        callbacks=[WorseningValidation(), stopping, checkpoint],
    )  # fmt: skip
    task = PositionRegressionTask(arch="tiny", input_size=SIZE, lr=0.01, plot_residuals=False)
    trainer.fit(task, datamodule, ckpt_path=ckpt_path)
    return trainer, stopping


def test_last_is_the_epoch_that_ran_not_the_last_improvement(tmp_path):
    torch.set_num_threads(1)
    data = write_fake_dataset(tmp_path / "pairs", name="pairs", splits={"train": 4, "val": 2})
    datamodule = StereoPairDataModule(str(data), size=SIZE, batch_size=4)
    _fit(tmp_path, datamodule, max_epochs=3)  # then "killed": epochs 1 and 2 did not improve
    last = torch.load(tmp_path / "checkpoints/last.ckpt", weights_only=True)
    assert last["epoch"] == 2
    assert [p.name for p in (tmp_path / "checkpoints").glob("best_*")] == ["best_epoch000.ckpt"]
    stopping_state = next(v for k, v in last["callbacks"].items() if "EarlyStopping" in k)
    assert stopping_state["wait_count"] == 2

    trainer, stopping = _fit(tmp_path, datamodule, 4, tmp_path / "checkpoints/last.ckpt")
    assert trainer.current_epoch == 4 and stopping.wait_count == 3  # one epoch more, not three


def test_a_full_disk_names_the_checkpoint_not_the_staging_copy(tmp_path, monkeypatch):
    import errno

    from lightning.pytorch.callbacks import ModelCheckpoint

    def full_disk(self, trainer, filepath):
        open(filepath, "wb").write(b"half a checkpoint")
        raise OSError(errno.ENOSPC, "No space left on device", "/tmp/tmpabc123")

    monkeypatch.setattr(ModelCheckpoint, "_save_checkpoint", full_disk)
    checkpoint = AtomicModelCheckpoint(dirpath=tmp_path)
    with pytest.raises(OSError) as error:
        checkpoint._save_checkpoint(None, str(tmp_path / "last.ckpt"))
    assert error.value.filename == str(tmp_path / "last.ckpt") and error.value.errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []
