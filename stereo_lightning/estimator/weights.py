"""The estimator's weights file: the key-point network's tensors and everything the estimator
needs beside them (the rig it was trained through, σ's temperatures, the trust bound, ICP's
fitted bias, the model card's facts), in one ``.npz`` read without pickle.

Every array is a plain numeric array; the metadata is one JSON string stored as a unicode
array, so ``numpy.load(..., allow_pickle=False)`` reads the whole file and nothing in it can
run code.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stereo_lightning.errors import InputError

FORMAT = "stereo-lightning estimator weights 1"
METADATA_ENTRY = "__metadata__"
MAX_WEIGHTS_BYTES = 64 * 2**20  # the shipped file is ~2.5 MB; a larger one is not ours


class WeightsError(InputError):
    """A weights file that is not the estimator's: the message names the file and why."""


@dataclass(frozen=True)
class EstimatorWeights:
    """``state``: the network's state dict as numpy arrays (its architecture tag included);
    ``metadata``: ``family``, ``card`` (the training set's dataset card: its rig and rules),
    ``keypoint_sigma_temperature``, ``trust_sigma_m``, ``finishes`` (per finish resolution
    "WxH": the hybrid's ``sigma_temperature`` and ``icp_bias``, AxisBias fields or None) and
    ``model_card`` (data, recipe, command, commit, test figures, machine)."""

    state: dict[str, np.ndarray]
    metadata: dict = field(default_factory=dict)

    def save(self, path: Path) -> Path:
        path = Path(path)
        if path.suffix != ".npz":
            raise WeightsError(f"{path}: estimator weights are written as .npz")
        entries = {name: np.asarray(value) for name, value in self.state.items()}
        if any(a.dtype == object for a in entries.values()):
            raise WeightsError(f"{path}: every weight must be a numeric array")
        metadata = {"format": FORMAT, **self.metadata}
        entries[METADATA_ENTRY] = np.array(json.dumps(metadata, sort_keys=True))
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **entries)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: Path) -> EstimatorWeights:
        path = Path(path)
        if not path.is_file():
            raise WeightsError(f"{path}: no such weights file")
        if path.stat().st_size > MAX_WEIGHTS_BYTES:
            raise WeightsError(f"{path}: {path.stat().st_size} bytes, not estimator weights")
        try:
            with np.load(path, allow_pickle=False) as found:
                entries = {name: found[name] for name in found.files}
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as error:
            first = (str(error).splitlines() or [type(error).__name__])[0]
            raise WeightsError(f"{path}: not an estimator weights file ({first})") from None
        text = entries.pop(METADATA_ENTRY, None)
        try:
            metadata = json.loads(str(text)) if text is not None else None
        except json.JSONDecodeError:
            metadata = None
        if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
            raise WeightsError(f"{path}: not an estimator weights file (no {FORMAT!r} metadata)")
        return cls(entries, metadata)

    def torch_state(self) -> dict:
        import torch

        return {name: torch.from_numpy(np.array(value)) for name, value in self.state.items()}


def state_from_checkpoint(checkpoint: Path) -> dict[str, np.ndarray]:
    """A trained run's state dict (read as data, never unpickled as code) as numpy arrays."""
    from stereo_lightning.models.registry import read_state_dict

    return {key: value.detach().cpu().numpy() for key, value in read_state_dict(checkpoint).items()
            if hasattr(value, "detach")}  # fmt: skip


def uncalibrated_weights(checkpoint: Path, card: dict, out: Path) -> Path:
    """A key-point run's checkpoint (read as data) as a weights file at ``out``, for the rig
    of ``card``: no σ temperature, trust bound or ICP bias (what ``ship_estimator`` adds)."""
    return EstimatorWeights(
        state_from_checkpoint(checkpoint), {"family": "a10", "card": card}
    ).save(out)
