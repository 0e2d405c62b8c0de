"""Attitude and uncertainty beside a thesis CNN's position, without touching the CNN.

``PoseCNN`` wraps a ``StereoCNN`` unchanged (its layers, its parameter count, its position
output) and reads the CNN's last hidden layer (32 units for the thesis CNNs) into two small
linear heads:

- **attitude**: 6 numbers, the first two columns of the rotation matrix before
  Gram–Schmidt (Zhou et al., "On the continuity of rotation representations", CVPR 2019).
  Every rotation has a neighbourhood of 6-vectors mapping smoothly onto it; Euler angles
  jump at ±180° and at gimbal lock, and a quaternion's q and −q are one rotation, so a
  network regressing either must learn a discontinuity (or the loss must handle the sign).
  The 6-D form needs neither. The loss is the squared Frobenius distance between the
  predicted and the true matrix (2·(3 − 2·cos θ − …), smooth everywhere, ∝ θ² for small θ).
  With ``allocentric``, the head regresses the attitude *relative to the line of sight* to
  the receiver, and the world attitude is ``ray_rotation(position) @ that``. An image shows
  the receiver as seen along its ray: 6 m off-axis at 15 m the same attitude looks 22° turned,
  four times the rotation noise, so a camera-frame target asks the network to undo the
  perspective of every position. Relative to the ray, the target is what the pixels show.
- **uncertainty**: per-axis log σ of the position in standardised units (σ in metres is
  σ_std · the train split's std per axis). See ``gaussian_nll`` for how it is trained.

The forward pass returns one tensor, (N, 3 + 6·attitude + 3·uncertainty): metres first, so
every consumer that reads ``[:, :3]`` sees the position it always saw.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.tagging import attach_architecture_tag

ALLOCENTRIC_TAG = "+attitude@ray"  # the tag of an attitude relative to the line of sight
LOG_SIGMA_RANGE = (-7.0, 3.0)  # σ in standardised units: from 0.1 % to 20× the target spread


class PoseCNN(nn.Module):
    def __init__(
        self,
        cnn: StereoCNN,
        attitude: bool = True,
        uncertainty: bool = False,
        allocentric: bool = False,
    ):
        super().__init__()
        if not (attitude or uncertainty):
            raise ValueError("PoseCNN needs attitude, uncertainty or both")
        if allocentric and not attitude:
            raise ValueError("PoseCNN: allocentric needs attitude")
        self.cnn = cnn
        self.name = cnn.name
        self.input_size = cnn.input_size
        self.attitude, self.uncertainty = attitude, uncertainty
        self.allocentric = allocentric
        hidden = cnn.regressor[-1].in_features
        self.attitude_head = nn.Linear(hidden, 6) if attitude else None
        self.log_sigma_head = nn.Linear(hidden, 3) if uncertainty else None
        on_meta = cnn.regressor[-1].weight.is_meta  # a shell for weights about to be loaded
        if attitude and not on_meta:  # start at the identity: columns (1, 0, 0), (0, 1, 0)
            nn.init.zeros_(self.attitude_head.weight)
            with torch.no_grad():
                self.attitude_head.bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0]))
        if uncertainty and not on_meta:  # start at σ = the target spread
            nn.init.zeros_(self.log_sigma_head.weight)
            nn.init.zeros_(self.log_sigma_head.bias)
        attach_architecture_tag(self, self.architecture)

    @property
    def architecture(self) -> str:
        attitude = ALLOCENTRIC_TAG if self.allocentric else "+attitude"
        heads = (attitude if self.attitude else "") + ("+sigma" if self.uncertainty else "")
        return f"{self.cnn.architecture}{heads}"

    @property
    def output_scaling(self):
        return self.cnn.output_scaling

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.cnn.check_input(x)
        hidden = self.cnn.regressor[:-1](self.cnn.features(x))
        position = self.cnn.output_scaling(self.cnn.regressor[-1](hidden))
        return torch.cat([position, *self.head_outputs(hidden)], dim=1)

    def head_outputs(self, hidden: torch.Tensor) -> list[torch.Tensor]:
        """The heads' columns from the CNN's last hidden layer (what the live predictors run
        beside their own form of the CNN)."""
        outputs = []
        if self.attitude_head is not None:
            outputs.append(self.attitude_head(hidden))
        if self.log_sigma_head is not None:
            outputs.append(self.log_sigma_head(hidden).clamp(*LOG_SIGMA_RANGE))
        return outputs

    def sigma_metres(self, log_sigma: torch.Tensor) -> torch.Tensor:
        return torch.exp(log_sigma.float()) * self.cnn.output_scaling.std.float()

    def split(self, output: torch.Tensor) -> dict[str, torch.Tensor]:
        """The forward pass's columns by meaning: position (metres), rotation (N, 3, 3, body
        → world), log_sigma (standardised units); with ``allocentric`` also
        ``relative_rotation``, the head's attitude relative to the line of sight."""
        parts = {"position": output[:, :3].contiguous()}
        column = 3
        if self.attitude:
            rotation = six_d_to_matrix(output[:, column : column + 6])
            if self.allocentric:
                parts["relative_rotation"] = rotation
                rotation = compose(ray_rotation(parts["position"]), rotation)
            parts["rotation"] = rotation
            column += 6
        if self.uncertainty:
            parts["log_sigma"] = output[:, column : column + 3]
        return parts


def six_d_to_matrix(six: torch.Tensor) -> torch.Tensor:
    """(N, 6) → (N, 3, 3): Gram–Schmidt on the two 3-vectors; they become the first two
    columns and their cross product the third."""
    a, b = six[:, :3].float(), six[:, 3:].float()
    first = F.normalize(a, dim=1)
    second = F.normalize(b - (first * b).sum(1, keepdim=True) * first, dim=1)
    return torch.stack([first, second, cross(first, second)], dim=2)


def ray_rotation(position: torch.Tensor) -> torch.Tensor:
    """(N, 3) → (N, 3, 3): the least rotation taking the rig's viewing direction (+X) onto the
    line of sight to ``position`` (from the rig's origin). Rodrigues' formula about X × d,
    written without a division by sin θ, so it is smooth at θ = 0."""
    direction = F.normalize(position.float(), dim=1)
    cosine = direction[:, 0]
    # axis · sin θ = X × d = (0, −d_z, d_y); R = I + [k]× + [k]×² / (1 + cos θ)
    zero = torch.zeros_like(cosine)
    k = torch.stack([zero, -direction[:, 2], direction[:, 1]], dim=1)
    k0, k1, k2 = k.unbind(1)
    skew = torch.stack(
        [
            torch.stack([zero, -k2, k1], dim=1),
            torch.stack([k2, zero, -k0], dim=1),
            torch.stack([-k1, k0, zero], dim=1),
        ],
        dim=1,
    )
    eye = torch.eye(3, dtype=skew.dtype, device=skew.device).expand_as(skew)
    return eye + skew + compose(skew, skew) / (1.0 + cosine).clamp_min(1e-6)[:, None, None]


def compose(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) @ (N, 3, 3) in float32 even under bf16 autocast (which would round a
    rotation to 0.2°), written out so that ONNX's exporter needs nothing special."""
    return (a.float()[:, :, :, None] * b.float()[:, None, :, :]).sum(2)


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(N, 3) × (N, 3), written out: ONNX's legacy exporter has no cross product."""
    a0, a1, a2 = a.unbind(1)
    b0, b1, b2 = b.unbind(1)
    return torch.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], dim=1)


def euler_to_matrix(angles_deg: torch.Tensor) -> torch.Tensor:
    """(N, 3) roll, pitch, yaw in degrees → (N, 3, 3), R = Rz(yaw) Ry(pitch) Rx(roll): the
    convention of ``stereo_lightning.rotations`` (tested equal)."""
    roll, pitch, yaw = torch.deg2rad(angles_deg.float()).unbind(1)
    cr, sr, cp, sp, cy, sy = (roll.cos(), roll.sin(), pitch.cos(), pitch.sin(), yaw.cos(),
                              yaw.sin())  # fmt: skip
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return torch.stack([torch.stack(row, dim=1) for row in rows], dim=1)


def matrix_to_euler(matrix: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) → (N, 3) roll, pitch, yaw in degrees (pitch in [−90°, 90°])."""
    pitch = torch.asin((-matrix[:, 2, 0]).clamp(-1.0, 1.0))
    roll = torch.atan2(matrix[:, 2, 1], matrix[:, 2, 2])
    yaw = torch.atan2(matrix[:, 1, 0], matrix[:, 0, 0])
    return torch.rad2deg(torch.stack([roll, pitch, yaw], dim=1))


def geodesic_deg(predicted: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    relative = compose(predicted, true.transpose(1, 2))
    cosine = (relative.diagonal(dim1=1, dim2=2).sum(1) - 1.0) / 2.0
    return torch.rad2deg(torch.acos(cosine.clamp(-1.0, 1.0)))


def rotation_loss(predicted: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """Mean squared Frobenius distance between rotation matrices (chordal; 8 sin²(θ/2))."""
    return ((predicted - true) ** 2).sum((1, 2)).mean()


def gaussian_nll(residual: torch.Tensor, log_sigma: torch.Tensor) -> torch.Tensor:
    """Per-axis Gaussian negative log-likelihood of standardised residuals, averaged.

    Kept stable three ways: log σ is what the head predicts (σ > 0 without a constraint) and
    is clamped to ``LOG_SIGMA_RANGE``; the caller passes the residual detached, so the NLL
    trains only σ and the position keeps the plain MSE of the thesis (a mean trained through
    the NLL learns to ignore the samples it calls uncertain); and the head starts at σ = 1
    (the target spread), where the gradient is moderate."""
    return (log_sigma + 0.5 * residual**2 * torch.exp(-2 * log_sigma)).mean() + 0.5 * math.log(
        2 * math.pi
    )
