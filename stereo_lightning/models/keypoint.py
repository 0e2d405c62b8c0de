"""The stereo key-point network: one small encoder–decoder run on each image of a pair with
shared weights, predicting K landmark heat maps and their sub-pixel offsets at stride 4.

The receiver fills much of the image (an A-10's 17.5 m span is 200–330 px of a 320 px frame at
12–20 m through the 70° rig), so telling a left wing tip from a right one, or the nose from the
tail, needs context from the whole aircraft: the encoder goes down to stride 32 (a receptive
field wider than the frame) and a feature pyramid brings that context back to the stride-4
grid the heat maps live on. A first design that stopped at stride 8 (a receptive field of
about 60 px) never learned which landmark was which (docs/keypoints.md).
"""

from __future__ import annotations

import re

import torch
import torch.nn.functional as F
from torch import nn

from stereo_lightning.models.tagging import attach_architecture_tag

STRIDE = 4
# The heat maps start at a probability of 0.1 everywhere (CenterNet's prior), so the focal
# loss's first steps are not spent unlearning a flat 0.5.
HEAT_PRIOR_BIAS = -2.19
# Channels per encoder level, as multiples of ``width``: strides 2, 4, 8, 16, 32.
LEVEL_WIDTHS = (1, 2, 4, 8, 8)


def _conv(inputs: int, outputs: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(inputs, outputs, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(outputs),
        nn.ReLU(inplace=True),
    )


class KeypointNet(nn.Module):
    """(N, 3, H, W) images → heat-map logits (N, K, ⌈H/4⌉, ⌈W/4⌉) and offsets (N, 2K, …)."""

    def __init__(self, landmarks: int, input_size: tuple[int, int, int], width: int = 16):
        super().__init__()
        channels = input_size[0]
        self.landmarks, self.input_size, self.width = landmarks, tuple(input_size), width
        widths = [width * m for m in LEVEL_WIDTHS]
        levels, previous = [], channels
        for i, outputs in enumerate(widths):
            # The stride-2 level is a single convolution: full-resolution work is the costliest.
            layers = [_conv(previous, outputs, 2)] + ([] if i == 0 else [_conv(outputs, outputs)])
            levels.append(nn.Sequential(*layers))
            previous = outputs
        self.encoder = nn.ModuleList(levels)
        decoder = 2 * width
        # Laterals for strides 4 … 32 (the encoder's levels 1 … 4).
        self.lateral = nn.ModuleList(nn.Conv2d(c, decoder, 1) for c in widths[1:])
        self.smooth = nn.ModuleList(_conv(decoder, decoder) for _ in widths[2:])
        self.head = _conv(decoder, decoder)
        self.heat = nn.Conv2d(decoder, landmarks, 1)
        self.offset = nn.Conv2d(decoder, 2 * landmarks, 1)
        nn.init.constant_(self.heat.bias, HEAT_PRIOR_BIAS)
        attach_architecture_tag(self, self.architecture)

    @property
    def architecture(self) -> str:
        c, h, w = self.input_size
        return f"keypoint-fpn[k{self.landmarks},w{self.width}]@{c}x{h}x{w}"

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features, x = [], images
        for level in self.encoder:
            x = level(x)
            features.append(x)
        pyramid = features[1:]  # strides 4 … 32
        top = self.lateral[-1](pyramid[-1])
        for i in range(len(pyramid) - 2, -1, -1):
            lateral = self.lateral[i](pyramid[i])
            up = F.interpolate(top, size=lateral.shape[-2:], mode="bilinear", align_corners=False)
            top = self.smooth[i](lateral + up)
        features = self.head(top)
        return self.heat(features), self.offset(features)


KEYPOINT_TAG = re.compile(
    r"keypoint-fpn\[k(?P<k>\d+),w(?P<width>\d+)\]@(?P<c>\d+)x(?P<h>\d+)x(?P<w>\d+)"
)


def build_from_tag(tag: str) -> KeypointNet | None:
    """The untrained network a tag names (the inverse of ``.architecture``), else None."""
    match = KEYPOINT_TAG.fullmatch(tag)
    if match is None:
        return None
    size = (int(match["c"]), int(match["h"]), int(match["w"]))
    return KeypointNet(int(match["k"]), size, int(match["width"]))
