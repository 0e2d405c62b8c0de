"""Callbacks the CLI always adds: early stopping counted in epochs, and a predictions writer."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch
from lightning.pytorch import LightningModule, Trainer
from lightning.pytorch.callbacks import BasePredictionWriter, EarlyStopping, ModelCheckpoint

from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.output_guard import refuse_destructive_output


class EpochEarlyStopping(EarlyStopping):
    """EarlyStopping whose patience is in epochs, as the thesis means it ("20 epochs").

    Lightning's `patience` counts validation checks; with `check_val_every_n_epoch` = k or
    `val_check_interval` < 1 that is not epochs. Here `patience_epochs` is converted into
    checks once the trainer is known.
    """

    def __init__(self, monitor: str = "val_rmse", patience_epochs: int = 20, **kwargs):
        if patience_epochs < 1:
            raise ValueError(f"patience_epochs must be at least 1, got {patience_epochs}")
        super().__init__(monitor=monitor, patience=patience_epochs, **kwargs)
        self.patience_epochs = patience_epochs

    def setup(self, trainer: Trainer, pl_module: LightningModule, stage: str) -> None:
        super().setup(trainer, pl_module, stage)
        every = trainer.check_val_every_n_epoch or 1
        interval = trainer.val_check_interval
        checks_per_epoch = 1.0 / interval if isinstance(interval, float) and interval < 1 else 1.0
        self.patience = max(1, math.ceil(self.patience_epochs * checks_per_epoch / every))


class AtomicModelCheckpoint(ModelCheckpoint):
    """ModelCheckpoint whose files appear whole or not at all: each is written under a
    temporary name beside its final one and renamed, so a kill during a write leaves the
    previous ``last.ckpt`` (and best checkpoint) intact for ``--ckpt_path last``.

    ``last.ckpt`` is written at the end of every epoch, improving or not: Lightning 2.6 writes
    it only when a top-k checkpoint was saved at the same step, so a fit killed after epochs
    that did not improve would resume from the last improvement and lose them. The callback
    runs after the other callbacks (Lightning orders checkpoints last), so the early-stopping
    count and the RNG states in the file are those of the epoch just ended."""

    def on_validation_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        super().on_validation_end(trainer, pl_module)
        if not self._should_save_on_train_epoch_end(trainer):
            self._save_last_if_missed(trainer)

    def on_train_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        if self._should_save_on_train_epoch_end(trainer):
            self._save_last_if_missed(trainer)

    def on_train_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        # Lightning 2.6 writes last.ckpt here even under fast_dev_run (into ./checkpoints);
        # a smoke run writes nothing.
        if not trainer.fast_dev_run:
            super().on_train_end(trainer, pl_module)

    def _save_last_if_missed(self, trainer: Trainer) -> None:
        # skipped: sanity check, fast_dev_run, or a checkpoint already written at this step
        if self.save_last and not self._should_skip_saving_checkpoint(trainer):
            self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))

    def _save_checkpoint(self, trainer: Trainer, filepath: str) -> None:
        final = Path(filepath)
        temporary = final.with_name(f".{final.name}.tmp-{os.getpid()}")
        try:
            super()._save_checkpoint(trainer, str(temporary))
        except OSError as error:
            # Lightning stages the file in the system's temp folder first: name the
            # checkpoint the user asked for, not the staging copy, and leave no half of it.
            temporary.unlink(missing_ok=True)
            raise OSError(error.errno, error.strerror, str(final)) from error
        if trainer.is_global_zero and temporary.exists():
            os.replace(temporary, final)
        trainer.strategy.barrier("atomic_checkpoint")
        self._last_checkpoint_saved = str(final)


OUTPUT_OPTION = "--prediction_writer.output"

# predict_step's optional outputs → their columns in the file.
EXTRA_OUTPUTS = {
    "attitude_pred": ("roll_pred", "pitch_pred", "yaw_pred"),
    "attitude_true": ("roll_true", "pitch_true", "yaw_true"),
    "sigma": ("sigma_x_m", "sigma_y_m", "sigma_z_m"),
    "low_confidence": ("low_confidence",),  # 1 where the estimate flags itself (key points)
}


class PredictionWriter(BasePredictionWriter):
    """Writes one Parquet of predictions: sample_id, split, x/y/z_pred, x/y/z_true (metres);
    with a pose task also roll/pitch/yaw_pred and _true (degrees) and sigma_x/y/z_m (metres).

    Args:
        output: the file; default ``<run folder>/predictions.parquet``.
        overwrite: replace an existing file (otherwise predicting refuses to start).
    """

    COLUMNS = ("sample_id", "split", "x_pred", "y_pred", "z_pred", "x_true", "y_true", "z_true")

    def __init__(self, output: str | None = None, overwrite: bool = False):
        super().__init__(write_interval="batch")
        self.output = output
        self.overwrite = overwrite
        self._rows: list[dict] = []
        self._path: Path | None = None

    def on_predict_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        log_dir = trainer.log_dir  # collective: every rank asks
        path = Path(self.output) if self.output else Path(log_dir or ".") / "predictions.parquet"
        root = getattr(trainer.datamodule, "root", None)
        refuse_destructive_output(path, [trainer.ckpt_path, root], what=OUTPUT_OPTION)
        if path.exists() and not self.overwrite:
            raise FileExistsError(
                f"{path} exists; pass --prediction_writer.overwrite true or another "
                "--prediction_writer.output"
            )
        self._path = path
        self._rows = []

    def write_on_batch_end(
        self, trainer, pl_module, prediction, batch_indices, batch, batch_idx, dataloader_idx
    ) -> None:
        rows = {key: prediction[key] for key in ("sample_id", "predicted", "target")}
        rows.update({key: prediction[key] for key in EXTRA_OUTPUTS if key in prediction})
        self._rows.append({**rows, "split": prediction["split"], "loader": dataloader_idx})

    def on_predict_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        if not self._rows:
            return
        # Split names travel as the loader's index: the same on every rank under DDP.
        names = {r["loader"]: r["split"] for r in self._rows}
        codes = torch.cat([torch.full_like(r["sample_id"], r["loader"]) for r in self._rows]).to(
            pl_module.device
        )
        sample_ids = torch.cat([r["sample_id"] for r in self._rows])
        predicted = torch.cat([r["predicted"] for r in self._rows])
        target = torch.cat([r["target"] for r in self._rows])
        extras = {
            key: torch.cat([r[key] for r in self._rows]).float()
            for key in EXTRA_OUTPUTS
            if key in self._rows[0]
        }
        if trainer.world_size > 1:  # ranks hold equal-length shards (padded by duplicates)
            sample_ids, predicted, target, codes = (
                pl_module.all_gather(t).flatten(0, 1)
                for t in (sample_ids, predicted, target, codes)
            )
            extras = {k: pl_module.all_gather(v).flatten(0, 1) for k, v in extras.items()}
        self._rows = []
        if not trainer.is_global_zero:
            return
        frame = {
            "sample_id": sample_ids.cpu().numpy().astype(np.int64),
            "split": np.array([names[int(c)] for c in codes.cpu()], dtype=object),
        }
        for axis, name in enumerate("xyz"):
            frame[f"{name}_pred"] = predicted[:, axis].cpu().double().numpy()
        for axis, name in enumerate("xyz"):
            frame[f"{name}_true"] = target[:, axis].cpu().double().numpy()
        for key, columns in EXTRA_OUTPUTS.items():
            if key in extras:
                for k, column in enumerate(columns):
                    frame[column] = extras[key][:, k].cpu().double().numpy()
        table = pa.table(frame)
        # Duplicates come only from DDP padding; keep one row per sample, sorted.
        _, first = np.unique(frame["sample_id"], return_index=True)
        table = table.take(pa.array(first))
        # What produced the rows beyond the checkpoint (the key points' geometry version).
        metadata = getattr(pl_module, "prediction_metadata", None)
        if metadata:
            table = table.replace_schema_metadata({k: str(v) for k, v in metadata.items()})
        assert self._path is not None
        self._path.parent.mkdir(parents=True, exist_ok=True)
        write_table(table, self._path)
