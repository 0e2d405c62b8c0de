"""BaseTask: the training behaviour shared by every position-regression task.

A task owns one network as the attribute ``model`` (a pure nn.Module from
stereo_lightning.models), an MSE loss on standardised (x, y, z), and the docs/thesis.md §6 metrics
per epoch with train_/val_/test_ prefixes. Validation and test also draw residual plots (error
against true value, per axis: thesis figs 10 and 17–20) into TensorBoard and as PNGs in the run
folder.

Targets are standardised per axis with the mean and std of the train split's targets, which the
task asks the DataModule for (``target_statistics()``) when fitting starts. They are stored in
the network itself (its ``output_scaling`` buffers, stereo_lightning.models.scaling), whose
output stays in metres: predictions, metrics, plots, checkpoints and exported networks are all
in metres; only ``train_loss``/``val_loss`` are in standardised units (1 ≈ predicting the
mean). Statistics already set (a trained network, a resumed run) are never replaced.

The network's architecture tag (e.g. ``yolo@3x180x320``) is stored in every checkpoint; loading
a checkpoint of another architecture or input size fails with one line before any tensor is
touched.
"""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch
from lightning.pytorch import LightningModule
from lightning.pytorch.utilities import rank_zero_info, rank_zero_warn
from torch import nn

from stereo_lightning.models.errors import ArchitectureMismatch, InputSizeMismatch
from stereo_lightning.models.registry import CHECKPOINT_ARCHITECTURE_KEY as ARCHITECTURE_KEY
from stereo_lightning.models.scaling import TargetScaling, fill_missing_scaling
from stereo_lightning.tasks.metrics import position_metric_collection
from stereo_lightning.tasks.tag_descriptions import describe_scalars
from stereo_lightning.tasks.tag_units import units_markdown

RNG_KEY = "stereo_lightning_rng_states"


def rng_states() -> dict:
    """torch's, numpy's and Python's global random states as tensors and plain numbers, which
    a checkpoint loaded with ``weights_only=True`` accepts."""
    _, keys, position, has_gauss, gauss = np.random.get_state()  # noqa: NPY002 - the global one
    version, python_state, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "position": int(position),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
        },
        "python": {"version": version, "state": list(python_state), "gauss_next": gauss_next},
    }


def restore_rng_states(states: dict) -> None:
    torch.set_rng_state(states["torch"])
    numpy = states["numpy"]
    keys = numpy["keys"].numpy().astype(np.uint32)
    np.random.set_state(  # noqa: NPY002
        ("MT19937", keys, numpy["position"], numpy["has_gauss"], numpy["gauss"])
    )
    python = states["python"]
    random.setstate((python["version"], tuple(python["state"]), python["gauss_next"]))


def adam(params, **options) -> torch.optim.Adam:
    """The thesis's optimiser, with the fused kernel: one pass over each parameter's memory
    instead of several. The CNN-LSTM's 50 M recurrent weights made the unfused step 0.27 s of
    a 1.1 s batch (bf16-mixed, AMX CPU); fused, 0.07–0.11 s. Same algorithm, so only float
    rounding differs."""
    return torch.optim.Adam(params, fused=True, **options)


class BaseTask(LightningModule, ABC):
    monitor = "val_rmse"
    mode = "min"
    # What a run is named after: this init arg, after ``run_name_tag`` (None: the class).
    run_name_arg: str | None = None
    run_name_tag = ""

    def __init__(self) -> None:
        super().__init__()
        # Collects the subclass's init args too (Lightning walks the __init__ frames).
        self.save_hyperparameters()
        self.model: nn.Module
        self.configure_models()
        self.configure_losses()
        self.configure_metrics()
        self._epoch_outputs: dict[str, list[tuple[torch.Tensor, torch.Tensor]]] = {}

    @classmethod
    def run_name_prefix(cls, init_args) -> str:
        """What a run of this task is called before its dataset's name (``yolo`` in
        ``runs/yolo-cnn-12-20-bg``), from the task's parsed ``init_args``."""
        if cls.run_name_arg is None:
            return cls.__name__.removesuffix("Task").lower()
        return f"{cls.run_name_tag}{init_args[cls.run_name_arg]}"

    @abstractmethod
    def configure_models(self) -> None:
        """Set ``self.model``."""

    @property
    @abstractmethod
    def input_shape(self) -> tuple[int, ...]:
        """The shape of one input sample, without the batch dimension."""

    @property
    def architecture(self) -> str:
        return self.model.architecture

    @property
    def target_scaling(self) -> TargetScaling:
        """The network's final de-standardisation, which the loss standardises with."""
        return self.model.output_scaling

    def configure_losses(self) -> None:
        self.criterion = nn.MSELoss()

    def configure_metrics(self) -> None:
        metrics = position_metric_collection()
        self.train_metrics = metrics.clone(prefix="train_")
        self.val_metrics = metrics.clone(prefix="val_")
        self.test_metrics = metrics.clone(prefix="test_")

    def configure_optimizers(self):
        trainable = [p for p in self.parameters() if p.requires_grad]
        return adam(trainable, lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.model(images)

    def setup(self, stage: str) -> None:
        if self.trainer.is_global_zero:  # other ranks' experiments write nothing
            for logger in self.loggers:
                describe_scalars(getattr(logger, "experiment", None))
        datamodule = getattr(self.trainer, "datamodule", None)
        size, channels = getattr(datamodule, "size", None), getattr(datamodule, "channels", None)
        if size is None or channels is None:
            return
        frames = getattr(datamodule, "frames", 1)
        data_shape = (channels, size[1], size[0])
        data_shape = (frames, *data_shape) if frames > 1 else data_shape
        if tuple(self.input_shape) != data_shape:
            shown = "x".join(str(n) for n in self.input_shape)
            raise InputSizeMismatch(
                f"data gives {'x'.join(map(str, data_shape))} samples "
                f"(data.size {list(size)}, {frames} frame(s)), the model takes {shown}"
            )
        if stage in ("fit", "fitting"):
            self.standardise_targets_from(datamodule)

    def standardise_targets_from(self, datamodule) -> None:
        """Set the target statistics from the DataModule's train split, unless the network
        already holds some (a checkpoint's are restored after setup and win anyway)."""
        scaling = self.target_scaling
        if not scaling.is_identity:
            return
        if not hasattr(datamodule, "target_statistics"):
            rank_zero_warn(
                "the DataModule has no target_statistics(): targets are not standardised"
            )
            return
        mean, std = datamodule.target_statistics()
        scaling.set_statistics(mean, std)
        shown = ", ".join(
            f"{a} {m:.3f} ± {d:.3f}" for a, m, d in zip("xyz", mean, std, strict=True)
        )
        rank_zero_info(f"targets standardised with the train split's statistics (m): {shown}")

    # -- steps ---------------------------------------------------------------------------------
    def _predict_and_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        predicted = self(batch["image"])  # metres
        scaling = self.target_scaling
        loss = self.criterion(scaling.standardise(predicted), scaling.standardise(batch["target"]))
        return predicted, loss

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        predicted, loss = self._predict_and_loss(batch)
        size = len(predicted)
        self.log(
            "train_loss", loss, on_step=True, on_epoch=True, prog_bar=True, batch_size=size,
            sync_dist=True,
        )  # fmt: skip
        self.train_metrics.update(predicted, batch["target"])
        self.log_dict(self.train_metrics, on_step=False, on_epoch=True, batch_size=size)
        return loss

    def _evaluation_step(self, batch: dict, stage: str) -> None:
        predicted, loss = self._predict_and_loss(batch)
        size = len(predicted)
        metrics = self.val_metrics if stage == "val" else self.test_metrics
        metrics.update(predicted, batch["target"])
        self.log(
            f"{stage}_loss", loss, on_step=False, on_epoch=True, batch_size=size, sync_dist=True
        )
        self.log_dict(
            metrics, on_step=False, on_epoch=True, prog_bar=stage == "val", batch_size=size
        )
        outputs = self._epoch_outputs.setdefault(stage, [])
        outputs.append((predicted.detach().float(), batch["target"].detach().float()))

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluation_step(batch, "val")

    def test_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluation_step(batch, "test")

    def predict_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> dict:
        return {
            "sample_id": batch["sample_id"],
            "predicted": self(batch["image"]).float(),
            "target": batch["target"].float(),
            "split": batch.get("split", ""),
        }

    # -- residual plots ------------------------------------------------------------------------
    def on_validation_epoch_start(self) -> None:
        self._epoch_outputs["val"] = []

    def on_test_epoch_start(self) -> None:
        self._epoch_outputs["test"] = []

    def on_train_epoch_start(self) -> None:
        self.log_learning_rates()

    def on_fit_start(self) -> None:
        # Once per run: the unit of every tag (stereo_lightning/tasks/tag_units.py).
        if not self.trainer.is_global_zero:
            return
        for logger in self.loggers:
            writer = getattr(logger, "experiment", None)
            if hasattr(writer, "add_text"):
                writer.add_text("units", units_markdown(), 0)

    def on_validation_end(self) -> None:
        """After each validation of a fit: keep the residual figure if this epoch is the best
        so far, and write ``hp_metric`` (TensorBoard's hparams view shows its last value) as
        the best monitored value so far (val_rmse, m), so a killed fit shows its best. The
        checkpoint callback itself updates its best only at the end of the training epoch,
        after this hook, so the best is followed here."""
        if self.trainer.sanity_checking or self.trainer.state.fn != "fit":
            return
        current = self.trainer.callback_metrics.get(self.monitor)
        previous = self._best_so_far()
        improved = current is not None and (previous is None or float(current) <= previous)
        if improved:
            self._best_monitored = float(current)
        self._save_val_figure(keep=improved)
        self._log_hp_metric(self._best_so_far())

    def on_train_end(self) -> None:
        self._log_hp_metric(self._best_so_far())

    def _best_so_far(self) -> float | None:
        """The lowest monitored value of this fit, a resumed one's earlier epochs included."""
        found = [getattr(self, "_best_monitored", None)]
        stored = getattr(self.trainer.checkpoint_callback, "best_model_score", None)
        found.append(None if stored is None else float(stored))
        found = [value for value in found if value is not None]
        return min(found) if found else None

    def _log_hp_metric(self, best: float | None) -> None:
        """Once per value and step: the end of training repeats the last validation's."""
        if best is None or not self.trainer.is_global_zero:
            return
        if getattr(self, "_hp_metric_logged", None) == (best, self.global_step):
            return
        self._hp_metric_logged = (best, self.global_step)
        for logger in self.loggers:
            logger.log_metrics({"hp_metric": best}, step=self.global_step)

    def learning_rate_names(self, groups: int) -> list[str]:
        """TensorBoard tags of the optimiser's parameter groups' learning rates."""
        return ["lr"] if groups == 1 else [f"lr_group{i}" for i in range(groups)]

    def log_learning_rates(self) -> None:
        optimizers = self.trainer.optimizers if self._trainer is not None else []
        if not optimizers:
            return
        groups = optimizers[0].param_groups
        for name, group in zip(self.learning_rate_names(len(groups)), groups, strict=True):
            self.log(name, float(group["lr"]), on_step=False, on_epoch=True, sync_dist=True)

    def on_validation_epoch_end(self) -> None:
        if not self.trainer.sanity_checking:
            self._plot_residuals("val")

    def on_test_epoch_end(self) -> None:
        self._plot_residuals("test")

    def _plot_residuals(self, stage: str) -> None:
        outputs = self._epoch_outputs.pop(stage, [])
        if not outputs or not self.hparams.get("plot_residuals", True):
            return
        predicted = torch.cat([p for p, _ in outputs])
        target = torch.cat([t for _, t in outputs])
        if self.trainer.world_size > 1:  # DistributedSampler pads ranks to equal lengths
            predicted = self.all_gather(predicted).flatten(0, 1)
            target = self.all_gather(target).flatten(0, 1)
        log_dir = self.trainer.log_dir  # a collective call: every rank asks
        if not self.trainer.is_global_zero:
            return
        from stereo_lightning.evaluation.plots import residual_figure, save_figure

        title = f"{self.architecture}, {stage}, epoch {self.current_epoch}"
        figure = residual_figure(predicted.cpu().numpy(), target.cpu().numpy(), title)
        for logger in self.loggers:
            if hasattr(logger.experiment, "add_figure"):
                logger.experiment.add_figure(
                    f"{stage}_residuals", figure, self.global_step, close=False
                )
        if self.trainer.loggers and not self.trainer.fast_dev_run:  # else log_dir is the cwd
            path = Path(log_dir) / f"residuals_{stage}.png"
            if stage == "val" and self.trainer.state.fn == "fit":
                # Kept until on_validation_end knows whether this epoch is the best checkpoint's:
                # the run folder's figure is the model the run hands on, not the last epoch.
                self._pending_val_figure = (figure, path)
                return
            save_figure(figure, path)
        else:
            import matplotlib.pyplot as plt

            plt.close(figure)

    def _save_val_figure(self, keep: bool) -> None:
        pending = getattr(self, "_pending_val_figure", None)
        self._pending_val_figure = None
        if pending is None:
            return
        figure, path = pending
        if keep:
            from stereo_lightning.evaluation.plots import save_figure

            figure.suptitle(f"{figure.get_suptitle()} (best so far)")
            save_figure(figure, path)
        else:
            import matplotlib.pyplot as plt

            plt.close(figure)

    # -- checkpoints ---------------------------------------------------------------------------
    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[ARCHITECTURE_KEY] = self.architecture
        # The random state at the end of the epoch: a fit resumed from this checkpoint shuffles
        # and augments its next epochs exactly as the uninterrupted fit would have.
        checkpoint[RNG_KEY] = rng_states()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        stored = checkpoint.get(ARCHITECTURE_KEY)
        if stored != self.architecture:
            raise ArchitectureMismatch(
                f"the checkpoint holds {stored or 'an unknown architecture'}, "
                f"this model is {self.architecture}"
            )
        # Checkpoints from before the target scaling were trained in metres: the identity.
        fill_missing_scaling(self.model, checkpoint.get("state_dict", {}), prefix="model.")
        fitting = self._trainer is not None and self.trainer.state.fn == "fit"
        if RNG_KEY in checkpoint and fitting:
            restore_rng_states(checkpoint[RNG_KEY])
