"""An architecture tag that travels inside every ``state_dict``.

Each network stores its tag (e.g. ``yolo@3x180x320``) as a small uint8 buffer, ``architecture_tag``,
and refuses, before any tensor is copied, a state dict whose tag names another architecture.
A buffer rather than ``get_extra_state``: every value of the state dict stays a tensor, which
TorchScript, the ONNX exporter and ``weights_only`` loading all expect.
"""

from __future__ import annotations

import torch
from torch import nn

from stereo_lightning.models.errors import ArchitectureMismatch

TAG_KEY = "architecture_tag"


def encode_tag(tag: str) -> torch.Tensor:
    # An explicit CPU device: the tag stays readable on a model built on the meta device.
    return torch.tensor(list(tag.encode("ascii")), dtype=torch.uint8, device="cpu")


def decode_tag(value: object) -> str | None:
    """The tag a state-dict value holds, or None if it is not a tag."""
    if isinstance(value, torch.Tensor) and value.dtype == torch.uint8 and value.dim() == 1:
        if value.is_meta:
            return None
        try:
            return bytes(value.tolist()).decode("ascii")
        except UnicodeDecodeError:
            return None
    return None


def attach_architecture_tag(module: nn.Module, tag: str) -> None:
    """Store ``tag`` with the module's weights and check it whenever weights are loaded."""
    module.register_buffer(TAG_KEY, encode_tag(tag))
    module.register_load_state_dict_pre_hook(_refuse_other_architectures)


def _refuse_other_architectures(module, state_dict, prefix, *_ignored) -> None:
    key = prefix + TAG_KEY
    if key not in state_dict:
        return  # strict loading reports the missing key; registry.load_weights fills it in
    stored = decode_tag(state_dict[key])
    if stored != module.architecture:
        raise ArchitectureMismatch(
            f"weights are for {stored}, this network is {module.architecture}"
        )
