"""The stereo key-point model as a LightningModule (docs/keypoints.md).

Training minimises the heat maps' focal loss and the offsets' L1 on both images of each pair.
Every validation and test step also decodes the landmarks, triangulates them through the
dataset's rig and fits the family's template, so the logged position metrics (``val_rmse`` and
the rest, in metres) are those of the whole estimator and early stopping watches what a user
gets. Training steps log the loss only (no train_rmse): the geometry would cost as much as
the network there.
"""

from __future__ import annotations

from typing import ClassVar

import torch

from stereo_lightning.keypoints.estimator import KeypointGeometry
from stereo_lightning.keypoints.geometry import GEOMETRY_METADATA_KEY, GEOMETRY_VERSION
from stereo_lightning.keypoints.heatmaps import focal_loss, heatmap_targets, offset_loss
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.models.errors import ModelError
from stereo_lightning.models.keypoint import STRIDE, KeypointNet
from stereo_lightning.models.tagging import TAG_KEY, encode_tag
from stereo_lightning.tasks.base import BaseTask


class KeypointTask(BaseTask):
    """Args:
    input_size: (W, H) of each image the network sees (the DataModule resizes to it).
    family: the receiver family whose landmarks are detected (a10, fighter, transport), or a
        list of them for a set that mixes families: heat map k is then landmark k of the
        family each pair shows (the DataModule says which), as many maps as the largest has.
    width: channels of the network's first stage.
    lr, weight_decay: Adam's.
    offset_weight: weight of the offsets' L1 beside the heat maps' focal loss.
    sigma_cells: spread of the target Gaussians, in heat-map cells (4 px).
    min_confidence: a landmark counts as detected above this peak probability.
    lr_patience_epochs, lr_factor: the learning rate is multiplied by ``lr_factor`` after this
        many epochs without a better ``val_rmse`` (0: constant). At a constant 1e-3 the first
        813-pair fit's validation RMSE swung between 0.86 and 1.5 m from epoch to epoch.
    """

    def __init__(
        self,
        input_size: tuple[int, int] = (320, 180),
        family: str | list[str] = "a10",
        width: int = 16,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        offset_weight: float = 1.0,
        sigma_cells: float = 1.0,
        min_confidence: float = 0.1,
        plot_residuals: bool = True,
        lr_patience_epochs: int = 3,
        lr_factor: float = 0.3,
    ):
        super().__init__()

    @property
    def families(self) -> list[str]:
        family = self.hparams.family
        return [family] if isinstance(family, str) else list(family)

    @property
    def input_shape(self) -> tuple[int, int, int]:
        width, height = self.hparams.input_size
        return (6, height, width)

    def configure_optimizers(self):
        optimizer = super().configure_optimizers()
        if self.hparams.lr_patience_epochs <= 0:
            return optimizer
        plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode=self.mode, factor=self.hparams.lr_factor,
            patience=self.hparams.lr_patience_epochs,
        )  # fmt: skip
        return {"optimizer": optimizer,
                "lr_scheduler": {"scheduler": plateau, "monitor": self.monitor}}  # fmt: skip

    def configure_models(self) -> None:
        if self.hparams.lr <= 0:
            raise ModelError(f"lr must be positive, got {self.hparams.lr}")
        if self.hparams.lr_patience_epochs < 0 or not 0 < self.hparams.lr_factor < 1:
            raise ModelError(
                "lr_patience_epochs must be ≥ 0 and lr_factor in (0, 1), got "
                f"{self.hparams.lr_patience_epochs} and {self.hparams.lr_factor}"
            )
        try:
            templates = [template(name) for name in self.families]
        except KeyError as error:
            raise ModelError(f"family: unknown receiver family {error.args[0]!r}") from None
        # Saved with the weights: the (first) template the landmarks were trained against.
        points = templates[0][1]
        self.register_buffer("template_points", torch.tensor(points, dtype=torch.float64))
        width, height = self.hparams.input_size
        count = max(len(names) for names, _ in templates)
        self.model = KeypointNet(count, (3, height, width), self.hparams.width)
        self._geometry = None
        self._pair_rigs = None  # the DataModule's per-pair true rigs, where it is told them
        self._data_families: list[str] | None = None  # what a batch's family_index indexes

    prediction_metadata: ClassVar[dict[str, str]] = {GEOMETRY_METADATA_KEY: GEOMETRY_VERSION}

    def standardise_targets_from(self, datamodule) -> None:
        """Nothing to standardise: the network regresses pixels, the geometry metres."""

    def setup(self, stage: str) -> None:
        super().setup(stage)
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is not None and hasattr(datamodule, "rig"):
            noise = getattr(datamodule, "rotation_noise_deg", lambda: None)()
            self._geometry = KeypointGeometry(
                datamodule.rig(), self.families, tuple(self.hparams.input_size), STRIDE,
                self.hparams.min_confidence, max_attitude_deg=noise,
            )  # fmt: skip
            self._data_families = getattr(datamodule, "families", lambda: self.families[:1])()
            unknown = sorted(set(self._data_families) - set(self.families))
            if unknown:
                raise ModelError(
                    f"the dataset holds receiver famil{'y' if len(unknown) == 1 else 'ies'} "
                    f"{', '.join(unknown)} the model was not given (family: {self.families})"
                )
            self._pair_rigs = getattr(datamodule, "pair_rigs", None)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        # Checkpoints written before the network carried its architecture tag.
        checkpoint.get("state_dict", {}).setdefault(
            f"model.{TAG_KEY}", encode_tag(self.model.architecture)
        )
        super().on_load_checkpoint(checkpoint)

    # -- the network on both images --------------------------------------------------------
    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 6, H, W) pairs → heat maps and offsets of (2N, …): the N left images, then the
        N right ones, through the same weights."""
        both = torch.cat([images[:, :3], images[:, 3:]], dim=0)
        return self.model(both)

    def _loss(self, heat, offsets, batch) -> torch.Tensor:
        n = len(batch["image"])
        pixels = batch["landmarks"].transpose(0, 1).reshape(2 * n, -1, 2)
        visible = batch["landmark_visible"].transpose(0, 1).reshape(2 * n, -1)
        targets, offset_targets, peaks, on_grid = heatmap_targets(
            pixels, visible, heat.shape[-2:], STRIDE, self.hparams.sigma_cells
        )
        return focal_loss(heat, targets) + self.hparams.offset_weight * offset_loss(
            offsets, offset_targets, peaks, on_grid
        )

    # -- from heat maps to a pose ----------------------------------------------------------
    def estimate(self, heat: torch.Tensor, offsets: torch.Tensor, rigs=None, batch=None) -> dict:
        """Per pair: position (N, 3) m, attitude (N, 3) deg, σ (N, 3) m, landmarks used (N,);
        ``rigs``, one per pair, to triangulate through instead of the nominal rig; ``batch``
        says each pair's receiver family where the model knows several."""
        if self._geometry is None:
            raise ModelError("the key-point model needs its DataModule's rig to triangulate")
        families = None
        if batch is not None and "family_index" in batch and len(self.families) > 1:
            families = [self._data_families[i] for i in batch["family_index"].tolist()]
        return self._geometry.poses(heat, offsets, rigs, families)

    def _predict_and_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        heat, offsets = self(batch["image"])
        loss = self._loss(heat, offsets, batch)
        found = self.estimate(heat, offsets, batch=batch)
        predicted = torch.as_tensor(found["position"], dtype=torch.float32, device=loss.device)
        return predicted, loss

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        """The heat-map and offset losses only: the geometry runs on validation and test,
        where the position metrics are logged (a training epoch stays a network's cost)."""
        heat, offsets = self(batch["image"])
        loss = self._loss(heat, offsets, batch)
        self.log(
            "train_loss", loss, on_step=True, on_epoch=True, prog_bar=True,
            batch_size=len(batch["image"]), sync_dist=True,
        )  # fmt: skip
        return loss

    def predict_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> dict:
        """Predictions triangulate through each pair's true rig where the DataModule is told
        it (``rig: true``); training, validation and test always through the nominal one."""
        heat, offsets = self(batch["image"])
        rigs = None if self._pair_rigs is None else self._pair_rigs(batch["sample_id"].tolist())
        found = self.estimate(heat, offsets, rigs, batch)
        return {
            "sample_id": batch["sample_id"],
            "predicted": torch.as_tensor(found["position"], dtype=torch.float32),
            "target": batch["target"].float(),
            "attitude_pred": torch.as_tensor(found["attitude"], dtype=torch.float32),
            "attitude_true": batch["attitude"].float(),
            "sigma": torch.as_tensor(found["sigma"], dtype=torch.float32),
            "low_confidence": torch.as_tensor(found["low_confidence"])[:, None],
            "split": batch.get("split", ""),
        }
