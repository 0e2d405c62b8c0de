"""An exact, faster inference form of a trained CNN: up-sampling folded into the next conv.

In YOLO-inspired, a nearest-neighbour ×2 up-sampling is followed by a 5×5 "same" conv on the
up-sampled map (162×302): the largest single layer, ~30 % of the network's multiply-adds.
Every output pixel (2a + p, 2b + q) of that pair only sees low-resolution pixels a − 1 … a + 1,
b − 1 … b + 1, with weights that depend on the phase (p, q) alone. So the pair equals one 3×3
conv on the low-resolution map with 4× the output channels (one set per phase, the 5×5 taps
that land on the same low-resolution pixel summed) followed by a pixel shuffle — the same
arithmetic up to float rounding, with 1/2.8 of the multiply-adds and no up-sampled copy. The
zero padding also carries over exactly: a padded row of the up-sampled map is a padded row of
the low-resolution one.

Training keeps the thesis's layer structure; this form is for the live predictors and timing.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from stereo_lightning.models.cnn import StereoCNN
from stereo_lightning.models.tagging import TAG_KEY, encode_tag


def _foldable(upsample: nn.Module, conv: nn.Module) -> bool:
    return (
        isinstance(upsample, nn.Upsample)
        and upsample.mode == "nearest"
        and upsample.scale_factor in (2, 2.0, (2, 2), (2.0, 2.0))
        and isinstance(conv, nn.Conv2d)
        and conv.stride == (1, 1)
        and conv.dilation == (1, 1)
        and conv.groups == 1
        and conv.kernel_size[0] == conv.kernel_size[1]
        and conv.kernel_size[0] % 2 == 1
        and conv.padding == (conv.kernel_size[0] // 2,) * 2
        and conv.padding_mode == "zeros"
    )


def fold_upsample_into_conv(conv: nn.Conv2d) -> nn.Sequential:
    """The polyphase equivalent of ``Upsample(2, nearest)`` then ``conv`` ("same" padding)."""
    out_channels, in_channels, kernel, _ = conv.weight.shape
    pad = kernel // 2
    low_first = -((pad + 1) // 2)  # lowest low-resolution offset any phase reaches
    low_kernel = (1 + pad) // 2 - low_first + 1
    weight = conv.weight.detach()
    phases = torch.zeros(out_channels, 2, 2, in_channels, low_kernel, low_kernel)
    for p in range(2):
        for du in range(-pad, pad + 1):
            row = (p + du) // 2 - low_first
            for q in range(2):
                for dv in range(-pad, pad + 1):
                    col = (q + dv) // 2 - low_first
                    phases[:, p, q, :, row, col] += weight[:, :, du + pad, dv + pad]
    folded = nn.Conv2d(in_channels, 4 * out_channels, low_kernel, padding=-low_first)
    with torch.no_grad():
        # PixelShuffle(2) reads channel c·4 + p·2 + q as phase (p, q) of output channel c.
        folded.weight.copy_(phases.reshape(4 * out_channels, in_channels, low_kernel, low_kernel))
        folded.bias.copy_(conv.bias.detach().repeat_interleave(4))
    return nn.Sequential(folded, nn.PixelShuffle(2))


def inference_cnn(cnn: StereoCNN) -> StereoCNN:
    """A copy of ``cnn`` in eval mode with every foldable up-sampling folded; same outputs.

    Its layers differ from the architecture's, so its weights carry the tag
    ``<architecture>+folded`` and no network accepts them: build the inference form from the
    trained weights each time rather than saving it."""
    fast = copy.deepcopy(cnn).eval()
    layers = list(fast.features)
    rebuilt: list[nn.Module] = []
    i = 0
    while i < len(layers):
        if i + 1 < len(layers) and _foldable(layers[i], layers[i + 1]):
            rebuilt.append(fold_upsample_into_conv(layers[i + 1]))
            i += 2
        else:
            rebuilt.append(layers[i])
            i += 1
    if len(rebuilt) != len(layers):
        fast.features = nn.Sequential(*rebuilt)
        fast.register_buffer(TAG_KEY, encode_tag(f"{cnn.architecture}+folded"))
    return fast
