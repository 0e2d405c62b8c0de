"""The CNN-LSTM of thesis chapter IV (docs/thesis.md §4).

The CNN turns each of the 4 difference images into (x, y, z); each axis then has its own LSTM
(one layer, 2,048 hidden units, input size 1) over that axis's 4 values, followed by Dense(1);
the three outputs are concatenated and pass a Dense(3→3). The label is the position in the
last frame. The thesis does not show an activation after the Dense(1)s or the Dense(3→3), and
a regression output needs none, so both are linear. Like the CNN, the head ends in a fixed
de-standardisation (``head.output_scaling``, buffers): the Dense(3→3) regresses standardised
targets, the head's output is in metres. The CNN keeps its own scaling, so it hands the LSTMs
per-frame positions in metres, as it did when it was trained on its own.

Beyond the thesis (docs/pose.md): with a ``PoseCNN`` as its CNN the network also gives the
attitude, from the last frame's attitude head (the recurrent part refines position only), and
with ``uncertainty`` a per-axis log σ read from each axis's last LSTM state by a Dense(1) beside
the readout. The output then has PoseCNN's layout: position (metres), 6-D rotation, log σ.
"""

from __future__ import annotations

import torch
from torch import nn

from stereo_lightning.models.cnn import StereoCNN, keras_init_
from stereo_lightning.models.errors import InputSizeMismatch
from stereo_lightning.models.pose import (
    LOG_SIGMA_RANGE,
    PoseCNN,
    compose,
    ray_rotation,
    six_d_to_matrix,
)
from stereo_lightning.models.recurrent import KerasLSTM
from stereo_lightning.models.scaling import TargetScaling
from stereo_lightning.models.tagging import attach_architecture_tag

AXES = ("x", "y", "z")
THESIS_HIDDEN = 2048
THESIS_SEQUENCE_LENGTH = 4


class AxisBranch(nn.Module):
    """One axis: its LSTM over the per-frame values, then Dense(1) (and, with uncertainty, a
    Dense(1) to log σ beside it)."""

    def __init__(self, hidden_size: int, uncertainty: bool = False):
        super().__init__()
        self.lstm = KerasLSTM(1, hidden_size)
        self.readout = nn.Linear(hidden_size, 1)
        self.log_sigma = nn.Linear(hidden_size, 1) if uncertainty else None

    def forward(self, values: torch.Tensor) -> torch.Tensor:  # (B, T, 1) → (B, 1) or (B, 2)
        hidden = self.lstm(values)
        if self.log_sigma is None:
            return self.readout(hidden)
        return torch.cat([self.readout(hidden), self.log_sigma(hidden)], dim=-1)


class AxisLSTMHead(nn.Module):
    """(B, T, 3) per-frame positions → (B, 3) position in the last frame, in metres:
    ``output_scaling(mix(readouts))``."""

    def __init__(self, hidden_size: int = THESIS_HIDDEN, uncertainty: bool = False):
        super().__init__()
        self.hidden_size = hidden_size
        self.uncertainty = uncertainty
        self.axes = nn.ModuleDict({axis: AxisBranch(hidden_size, uncertainty) for axis in AXES})
        self.mix = nn.Linear(len(AXES), len(AXES))
        self.output_scaling = TargetScaling(len(AXES))
        keras_init_(self)  # the Dense layers; each LSTM initialises itself
        for branch in self.axes.values():
            if branch.log_sigma is not None and not branch.log_sigma.weight.is_meta:
                nn.init.zeros_(branch.log_sigma.weight)  # start at σ = the target spread
                nn.init.zeros_(branch.log_sigma.bias)

    def forward(self, per_frame: torch.Tensor) -> torch.Tensor:
        """(B, T, 3) → (B, 3) metres, or with uncertainty (B, 6): metres, then log σ.

        Always in fp32, under bf16 autocast too: the LSTMs read metres, and bf16's 8
        significant bits round ranges of 16–32 m to steps of 12.5 cm, half the most a receiver
        moves between two frames, which is what they are there to read (the streaming
        predictor runs this part in fp32 as well).
        """
        with torch.autocast(per_frame.device.type, enabled=False):
            return self._forward(per_frame.float())

    def _forward(self, per_frame: torch.Tensor) -> torch.Tensor:
        per_axis = [
            branch(per_frame[:, :, i : i + 1]) for i, branch in enumerate(self.axes.values())
        ]
        outputs = torch.cat(per_axis, dim=-1)  # (B, 3) or (B, 6) as x, σx, y, σy, z, σz
        if not self.uncertainty:
            return self.output_scaling(self.mix(outputs))
        position = self.output_scaling(self.mix(outputs[:, 0::2]))
        return torch.cat([position, outputs[:, 1::2].clamp(*LOG_SIGMA_RANGE)], dim=-1)


class CNNLSTM(nn.Module):
    """(B, T, C, H, W) sequence of difference images → (B, 3). The CNN runs once per frame,
    batch and time folded together. ``freeze_cnn`` is the thesis's Transfer-static: the CNN's
    parameters stop requiring gradients and its forward runs without building a graph."""

    def __init__(
        self,
        cnn: StereoCNN,
        hidden_size: int = THESIS_HIDDEN,
        sequence_length: int = THESIS_SEQUENCE_LENGTH,
        freeze_cnn: bool = False,
        uncertainty: bool = False,
    ):
        super().__init__()
        self.cnn = cnn
        self.head = AxisLSTMHead(hidden_size, uncertainty)
        self.attitude = isinstance(cnn, PoseCNN) and cnn.attitude
        self.uncertainty = uncertainty
        self.hidden_size = hidden_size
        self.sequence_length = sequence_length
        self.input_size = (sequence_length, *cnn.input_size)
        self.cnn_frozen = False
        self.set_cnn_frozen(freeze_cnn)
        attach_architecture_tag(self, self.architecture)

    def set_cnn_frozen(self, frozen: bool) -> None:
        """Freeze (or thaw) the CNN: no gradients, and its forward builds no graph."""
        self.cnn_frozen = frozen
        self.cnn.requires_grad_(not frozen)

    @property
    def architecture(self) -> str:
        tag = f"cnn_lstm[{self.cnn.architecture},h{self.hidden_size},t{self.sequence_length}]"
        return tag + ("+sigma" if self.uncertainty else "")

    def check_input(self, x: torch.Tensor) -> None:
        if torch.jit.is_tracing():  # shapes are fixed by the example input; no Python check
            return
        if x.dim() != 5 or tuple(x.shape[1:]) != self.input_size:
            t, c, h, w = self.input_size
            raise InputSizeMismatch(
                f"CNN-LSTM on {self.cnn.name} expects input (B, {t}, {c}, {h}, {w}), "
                f"got {tuple(x.shape)}"
            )

    def per_frame_positions(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C, H, W) → the CNN's (B, T, 3)."""
        batch, steps = x.shape[:2]
        if self.cnn_frozen:
            with torch.no_grad():
                return self.cnn(x.flatten(0, 1)).view(batch, steps, -1)
        return self.cnn(x.flatten(0, 1)).view(batch, steps, -1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.check_input(x)
        per_frame = self.per_frame_positions(x)
        if not (self.attitude or self.uncertainty):
            return self.head(per_frame)
        head = self.head(per_frame[:, :, :3].contiguous())
        outputs = [head[:, :3]]
        if self.attitude:  # the last frame's attitude head
            outputs.append(per_frame[:, -1, 3:9])
        if self.uncertainty:
            outputs.append(head[:, 3:])
        return torch.cat(outputs, dim=1)

    def split(self, output: torch.Tensor) -> dict[str, torch.Tensor]:
        """As ``PoseCNN.split``: position (metres), rotation (N, 3, 3), log_sigma."""
        parts = {"position": output[:, :3].contiguous()}
        if self.attitude:
            rotation = six_d_to_matrix(output[:, 3:9])
            if self.cnn.allocentric:  # relative to the line of sight to the refined position
                parts["relative_rotation"] = rotation
                rotation = compose(ray_rotation(parts["position"]), rotation)
            parts["rotation"] = rotation
        if self.uncertainty:
            parts["log_sigma"] = output[:, -3:]
        return parts

    def sigma_metres(self, log_sigma: torch.Tensor) -> torch.Tensor:
        return torch.exp(log_sigma.float()) * self.head.output_scaling.std.float()
