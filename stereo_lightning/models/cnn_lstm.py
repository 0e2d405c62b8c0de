"""The CNN-LSTM of thesis chapter IV (docs/thesis.md §4).

The CNN turns each of the 4 difference images into (x, y, z); each axis then has its own LSTM
(one layer, 2,048 hidden units, input size 1) over that axis's 4 values, followed by Dense(1);
the three outputs are concatenated and pass a Dense(3→3). The label is the position in the
last frame. The thesis does not show an activation after the Dense(1)s or the Dense(3→3), and
a regression output needs none, so both are linear. Like the CNN, the head ends in a fixed
de-standardisation (``head.output_scaling``, buffers): the Dense(3→3) regresses standardised
targets, the head's output is in metres. The CNN keeps its own scaling, so it hands the LSTMs
per-frame positions in metres, as it did when it was trained on its own.
"""

from __future__ import annotations

import torch
from torch import nn

from stereo_lightning.models.cnn import StereoCNN, keras_init_
from stereo_lightning.models.errors import InputSizeMismatch
from stereo_lightning.models.recurrent import KerasLSTM
from stereo_lightning.models.scaling import TargetScaling
from stereo_lightning.models.tagging import attach_architecture_tag

AXES = ("x", "y", "z")
THESIS_HIDDEN = 2048
THESIS_SEQUENCE_LENGTH = 4


class AxisBranch(nn.Module):
    """One axis: its LSTM over the per-frame values, then Dense(1)."""

    def __init__(self, hidden_size: int):
        super().__init__()
        self.lstm = KerasLSTM(1, hidden_size)
        self.readout = nn.Linear(hidden_size, 1)

    def forward(self, values: torch.Tensor) -> torch.Tensor:  # (B, T, 1) → (B, 1)
        return self.readout(self.lstm(values))


class AxisLSTMHead(nn.Module):
    """(B, T, 3) per-frame positions → (B, 3) position in the last frame, in metres:
    ``output_scaling(mix(readouts))``."""

    def __init__(self, hidden_size: int = THESIS_HIDDEN):
        super().__init__()
        self.hidden_size = hidden_size
        self.axes = nn.ModuleDict({axis: AxisBranch(hidden_size) for axis in AXES})
        self.mix = nn.Linear(len(AXES), len(AXES))
        self.output_scaling = TargetScaling(len(AXES))
        keras_init_(self)  # the Dense layers; each LSTM initialises itself

    def forward(self, per_frame: torch.Tensor) -> torch.Tensor:
        per_axis = [
            branch(per_frame[:, :, i : i + 1]) for i, branch in enumerate(self.axes.values())
        ]
        return self.output_scaling(self.mix(torch.cat(per_axis, dim=-1)))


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
    ):
        super().__init__()
        self.cnn = cnn
        self.head = AxisLSTMHead(hidden_size)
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
        return f"cnn_lstm[{self.cnn.architecture},h{self.hidden_size},t{self.sequence_length}]"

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
        return self.head(self.per_frame_positions(x))
