"""The stereo key-point network: one small encoder–decoder run on each image of a pair with
shared weights, predicting K landmark heat maps and their sub-pixel offsets at stride 4."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

STRIDE = 4
# The heat maps start at a probability of 0.1 everywhere (CenterNet's prior), so the focal
# loss's first steps are not spent unlearning a flat 0.5.
HEAT_PRIOR_BIAS = -2.19


def _block(inputs: int, outputs: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(inputs, outputs, 3, stride=stride, padding=1), nn.LeakyReLU(0.1, inplace=True)
    )


class KeypointNet(nn.Module):
    """(N, 3, H, W) images → heat-map logits (N, K, ⌈H/4⌉, ⌈W/4⌉) and offsets (N, 2K, …)."""

    def __init__(self, landmarks: int, input_size: tuple[int, int, int], width: int = 16):
        super().__init__()
        channels = input_size[0]
        self.landmarks, self.input_size, self.width = landmarks, tuple(input_size), width
        self.stride4 = nn.Sequential(
            _block(channels, width, 2), _block(width, width), _block(width, 2 * width, 2),
            _block(2 * width, 2 * width),
        )  # fmt: skip
        self.stride8 = nn.Sequential(_block(2 * width, 4 * width, 2), _block(4 * width, 4 * width))
        self.fuse = nn.Sequential(_block(6 * width, 2 * width), _block(2 * width, 2 * width))
        self.heat = nn.Conv2d(2 * width, landmarks, 1)
        self.offset = nn.Conv2d(2 * width, 2 * landmarks, 1)
        nn.init.constant_(self.heat.bias, HEAT_PRIOR_BIAS)

    @property
    def architecture(self) -> str:
        c, h, w = self.input_size
        return f"keypoint[k{self.landmarks},w{self.width}]@{c}x{h}x{w}"

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fine = self.stride4(images)
        coarse = F.interpolate(self.stride8(fine), size=fine.shape[-2:], mode="nearest")
        features = self.fuse(torch.cat([fine, coarse], dim=1))
        return self.heat(features), self.offset(features)
