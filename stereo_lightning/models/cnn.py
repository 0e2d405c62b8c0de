"""The thesis's single-frame CNNs (Appendix A, corrected in docs/thesis.md §4), and a tiny one.

Every network is built from a declarative spec: a list of layers, then the dense widths. The
thesis's Keras summaries are the source; the layer tables below are those summaries, so a reader
can check one against the other line by line. All activations are LeakyReLU except after the
last linear layer (3 outputs: x, y, z), which is followed by a fixed de-standardisation
(``output_scaling``, buffers; see stereo_lightning.models.scaling): the layers regress
standardised targets and the network's output is in metres.

Two Keras habits are kept on purpose, because the thesis trained with them:
- LeakyReLU's negative slope is Keras's default, 0.3 (PyTorch's default is 0.01);
- weights start Glorot-uniform and biases at zero (Keras's defaults).

Output sizes follow Keras: "same" keeps ceil(n / stride), "valid" gives floor((n − k) / s) + 1;
max-pooling floors; up-sampling is nearest-neighbour.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import torch
from torch import nn

from stereo_lightning.models.errors import InputSizeMismatch, ModelError
from stereo_lightning.models.scaling import TargetScaling
from stereo_lightning.models.tagging import attach_architecture_tag

KERAS_LEAKY_SLOPE = 0.3


@dataclass(frozen=True)
class Conv:
    channels: int
    kernel: int
    padding: str = "valid"  # "same" or "valid"
    stride: int = 1


@dataclass(frozen=True)
class MaxPool:
    size: int = 2


@dataclass(frozen=True)
class Upsample:
    factor: int = 2


Layer = Conv | MaxPool | Upsample


@dataclass(frozen=True)
class CNNSpec:
    name: str
    input_size: tuple[int, int, int]  # (channels, height, width)
    layers: tuple[Layer, ...]
    dense: tuple[int, ...]  # hidden widths; a linear layer with 3 outputs follows
    outputs: int = 3
    from_thesis: bool = True
    notes: str = field(default="", compare=False)

    @property
    def architecture(self) -> str:
        """Tag stored with the weights: name and input size, e.g. ``yolo@3x180x320``."""
        return f"{self.name}@{'x'.join(str(n) for n in self.input_size)}"


def _conv_out(n: int, conv: Conv) -> int:
    if conv.padding == "same":
        return math.ceil(n / conv.stride)
    return (n - conv.kernel) // conv.stride + 1


def feature_shapes(spec: CNNSpec) -> list[tuple[int, int, int]]:
    """(C, H, W) after every layer, computed without running anything (works for 447M-param
    Small on the meta device). Raises ModelError if the input is too small for the layers."""
    c, h, w = spec.input_size
    shapes = []
    for layer in spec.layers:
        if isinstance(layer, Conv):
            c, h, w = layer.channels, _conv_out(h, layer), _conv_out(w, layer)
        elif isinstance(layer, MaxPool):
            h, w = h // layer.size, w // layer.size
        else:
            h, w = h * layer.factor, w * layer.factor
        if h < 1 or w < 1:
            raise ModelError(
                f"{spec.name}: input {spec.input_size} is too small, layer {len(shapes) + 1} "
                f"({layer}) leaves {h}x{w}"
            )
        shapes.append((c, h, w))
    return shapes


def flatten_size(spec: CNNSpec) -> int:
    return math.prod(feature_shapes(spec)[-1])


_THESIS_HEAD = (Conv(8, 5, "same"), Conv(8, 5), Conv(8, 3))
_SIXTEENS = (Conv(16, 3), Conv(16, 3), Conv(16, 3))
_THIRTY_TWOS = (Conv(32, 3), Conv(32, 3), Conv(32, 3))

SMALL = CNNSpec(
    "small",
    (3, 360, 640),
    (*_THESIS_HEAD, *_SIXTEENS),  # flatten 16·348·628 = 3,496,704
    (128, 128, 64, 32),
)
MEDIUM = CNNSpec(
    "medium",
    (3, 180, 320),
    (*_THESIS_HEAD, *_SIXTEENS, *_THIRTY_TWOS),  # flatten 32·162·302 = 1,565,568
    (64, 256, 256, 128, 64, 32),
)
LARGE = CNNSpec(
    "large",
    (3, 180, 320),
    (*_THESIS_HEAD, *_SIXTEENS, *_THIRTY_TWOS),
    (128, 256, 512, 256, 128, 64, 32),
)
_YOLO_LAYERS = (
    *_THESIS_HEAD,
    MaxPool(),
    *_SIXTEENS,
    Upsample(),
    *_THESIS_HEAD,  # the same three convs again, on the up-sampled map
    MaxPool(),
    *_SIXTEENS,
    MaxPool(),
)
YOLO = CNNSpec("yolo", (3, 180, 320), _YOLO_LAYERS, (128, 128, 64, 32))  # flatten 16·36·71


def _with_strides(layers: tuple[Layer, ...], strides: tuple[int, ...]) -> tuple[Layer, ...]:
    convs = iter(strides)
    return tuple(
        Conv(layer.channels, layer.kernel, layer.padding, next(convs))
        if isinstance(layer, Conv)
        else layer
        for layer in layers
    )


# Full-train CNN-LSTM's CNN (thesis 4.3.1: "an increased stride in the deeper convolutional
# layers"; 50,435,898 params in all). Strides change no conv parameter, so the YOLO convs still
# hold 19,816; the remaining 48,939 − 19,816 = 29,123 for dense 128-128-64-32-3 force a flatten
# of 16, i.e. 16 channels at 1×1. Keeping every YOLO padding and stride ≤ 3, exactly three
# stride patterns reach 1×1; this one is the only one that leaves the first eight convs at
# stride 1 and puts all striding in the four deepest convs (9–12): 158×298 → conv9 s2 78×148
# → pool 39×74 → conv10 s3 13×24 → conv11 s2 6×11 → conv12 s3 2×3 → pool 1×1.
YOLO_STRIDED_STRIDES = (1, 1, 1, 1, 1, 1, 1, 1, 2, 3, 2, 3)
YOLO_STRIDED = CNNSpec(
    "yolo_strided",
    (3, 180, 320),
    _with_strides(_YOLO_LAYERS, YOLO_STRIDED_STRIDES),
    (128, 128, 64, 32),
    notes="strides chosen here; the thesis gives only the total parameter count",
)

TINY_DEFAULT_INPUT = (3, 36, 64)


def tiny_spec(input_size: tuple[int, int, int] = TINY_DEFAULT_INPUT) -> CNNSpec:
    """NOT from the thesis: a ~18k-parameter CNN (at 3×36×64) for tests and CPU smoke runs."""
    return CNNSpec(
        "tiny",
        tuple(int(n) for n in input_size),
        (Conv(8, 3, "same", 2), Conv(16, 3, "same", 2), MaxPool()),
        (32,),
        from_thesis=False,
        notes="test and smoke-run network, not from the thesis",
    )


class StereoCNN(nn.Module):
    """Difference image (N, C, H, W) → position (N, 3) in metres. The input size is fixed by the
    dense layer and checked in forward, so a mis-sized image fails with one line, not a matmul
    error. ``output_scaling`` holds the training targets' per-axis mean and std (buffers, set by
    the task before training; the identity in a fresh network)."""

    def __init__(self, spec: CNNSpec, negative_slope: float = KERAS_LEAKY_SLOPE):
        super().__init__()
        self.spec = spec
        self.name = spec.name
        self.input_size = spec.input_size
        self.features = nn.Sequential(*_feature_layers(spec, negative_slope))
        widths = (flatten_size(spec), *spec.dense)
        regressor: list[nn.Module] = [nn.Flatten()]
        for width_in, width_out in itertools.pairwise(widths):
            regressor += [nn.Linear(width_in, width_out), nn.LeakyReLU(negative_slope)]
        regressor.append(nn.Linear(widths[-1], spec.outputs))
        self.regressor = nn.Sequential(*regressor)
        self.output_scaling = TargetScaling(spec.outputs)
        keras_init_(self)
        attach_architecture_tag(self, self.architecture)

    @property
    def architecture(self) -> str:
        return self.spec.architecture

    def check_input(self, x: torch.Tensor) -> None:
        if torch.jit.is_tracing():  # shapes are fixed by the example input; no Python check
            return
        if x.dim() != 4 or tuple(x.shape[1:]) != self.input_size:
            c, h, w = self.input_size
            raise InputSizeMismatch(
                f"{self.name} CNN expects input (N, {c}, {h}, {w}), got {tuple(x.shape)}"
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.check_input(x)
        return self.output_scaling(self.regressor(self.features(x)))


def _feature_layers(spec: CNNSpec, negative_slope: float) -> list[nn.Module]:
    layers: list[nn.Module] = []
    channels = spec.input_size[0]
    for layer in spec.layers:
        if isinstance(layer, Conv):
            # Symmetric padding k//2 gives Keras's "same" output size ceil(n / s) for odd k.
            padding = layer.kernel // 2 if layer.padding == "same" else 0
            layers += [
                nn.Conv2d(channels, layer.channels, layer.kernel, layer.stride, padding),
                nn.LeakyReLU(negative_slope),
            ]
            channels = layer.channels
        elif isinstance(layer, MaxPool):
            layers.append(nn.MaxPool2d(layer.size))
        else:
            layers.append(nn.Upsample(scale_factor=layer.factor, mode="nearest"))
    return layers


def keras_init_(module: nn.Module) -> None:
    """Glorot-uniform weights and zero biases for every conv and linear layer (Keras's
    defaults). A no-op on the meta device, where there is nothing to fill."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d | nn.Linear) and not layer.weight.is_meta:
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)


THESIS_SPECS: dict[str, CNNSpec] = {s.name: s for s in (SMALL, MEDIUM, LARGE, YOLO, YOLO_STRIDED)}
