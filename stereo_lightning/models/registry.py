"""Build networks by name, and load weights only into the architecture they were trained for.

Every network's ``state_dict`` carries its architecture tag (buffer ``architecture_tag``), e.g.
``yolo@3x180x320`` or ``cnn_lstm[medium@3x180x320,h2048,t4]``; weights offered to another
architecture, or to the same CNN at another input size, raise ``ArchitectureMismatch`` naming
both. State dicts from Lightning checkpoints (keys under ``model.``), from ``torch.compile``
(``_orig_mod.``) or from a CNN-LSTM (a CNN under ``cnn.``) are found by their prefix.

Names: ``small``, ``medium``, ``large``, ``yolo`` (YOLO-inspired), ``yolo_strided`` (the
Full-train CNN-LSTM's CNN) and ``tiny`` (tests and smoke runs, not from the thesis). CNN-LSTM
variants: ``transfer_train``, ``transfer_static``, ``full_train``; hyphens are accepted.
The thesis's models: ``build_cnn_lstm("medium" or "yolo", "transfer_train", weights)``, …,
``build_cnn_lstm("yolo_strided", "full_train")``.
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn

from stereo_lightning.errors import CHECKPOINT_NOT_DATA
from stereo_lightning.models.cnn import (
    KERAS_LEAKY_SLOPE,
    THESIS_SPECS,
    TINY_DEFAULT_INPUT,
    CNNSpec,
    StereoCNN,
    tiny_spec,
)
from stereo_lightning.models.cnn_lstm import CNNLSTM, THESIS_HIDDEN, THESIS_SEQUENCE_LENGTH
from stereo_lightning.models.errors import (
    ArchitectureMismatch,
    ModelError,
    UnknownArchitecture,
    UnsafeCheckpoint,
)
from stereo_lightning.models.scaling import fill_missing_scaling
from stereo_lightning.models.tagging import TAG_KEY, decode_tag, encode_tag

# Where a LightningModule (tasks.base.BaseTask) writes its network's tag in a checkpoint.
CHECKPOINT_ARCHITECTURE_KEY = "stereo_lightning_architecture"

CNN_NAMES = (*THESIS_SPECS, "tiny")
VARIANTS = ("transfer_train", "transfer_static", "full_train")

StateSource = Mapping[str, object] | str | os.PathLike


def _canonical(name: str) -> str:
    return str(name).strip().lower().replace("-", "_")


def cnn_spec(name: str, input_size: tuple[int, int, int] | None = None) -> CNNSpec:
    key = _canonical(name)
    if key == "tiny":
        return tiny_spec(tuple(input_size) if input_size is not None else TINY_DEFAULT_INPUT)
    if key not in THESIS_SPECS:
        raise UnknownArchitecture(f"unknown CNN {name!r}; choose one of {', '.join(CNN_NAMES)}")
    spec = THESIS_SPECS[key]
    if input_size is not None and tuple(input_size) != spec.input_size:
        raise ArchitectureMismatch(
            f"CNN {key} is defined for input {spec.input_size}, not {tuple(input_size)}"
        )
    return spec


def build_cnn(
    name: str,
    *,
    input_size: tuple[int, int, int] | None = None,
    negative_slope: float = KERAS_LEAKY_SLOPE,
) -> StereoCNN:
    """A freshly initialised CNN. ``input_size`` (C, H, W) is free only for ``tiny``."""
    return StereoCNN(cnn_spec(name, input_size), negative_slope)


def build_cnn_lstm(
    cnn_name: str,
    variant: str,
    cnn_state_dict: StateSource | None = None,
    hidden: int = THESIS_HIDDEN,
    *,
    sequence_length: int = THESIS_SEQUENCE_LENGTH,
    cnn_input_size: tuple[int, int, int] | None = None,
    negative_slope: float = KERAS_LEAKY_SLOPE,
    uncertainty: bool = False,
) -> CNNLSTM:
    """The thesis's CNN-LSTM variants. Transfer variants need the trained CNN's weights (a
    state dict, a Lightning checkpoint dict, or a path to either); Full-train starts random.
    A transferred pose CNN (docs/pose.md) brings its attitude head; ``uncertainty`` adds the
    per-axis σ on the LSTM states."""
    key = _canonical(variant)
    if key not in VARIANTS:
        raise UnknownArchitecture(
            f"unknown CNN-LSTM variant {variant!r}; choose one of {', '.join(VARIANTS)}"
        )
    cnn = build_cnn(cnn_name, input_size=cnn_input_size, negative_slope=negative_slope)
    if key == "full_train" and cnn_state_dict is not None:
        raise ModelError("full_train starts from random CNN weights; pass no cnn_state_dict")
    if key != "full_train":
        if cnn_state_dict is None:
            raise ModelError(f"{key} needs the trained CNN's weights (cnn_state_dict)")
        cnn_state_dict = read_state_dict(cnn_state_dict)
        tag = architecture_of(cnn_state_dict)
        if tag.endswith(POSE_HEADS) and tag.startswith(f"{cnn.architecture}+"):
            cnn = build_from_architecture(tag, negative_slope)  # the pose CNN, heads and all
        load_weights(cnn, cnn_state_dict)
    return CNNLSTM(
        cnn, hidden, sequence_length, freeze_cnn=key == "transfer_static", uncertainty=uncertainty
    )


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


# ---------------------------------------------------------------- reading weights


def read_state_dict(source: StateSource) -> dict[str, object]:
    """A state dict from a dict, a Lightning checkpoint dict, or a file holding either."""
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        if not path.is_file():
            raise ModelError(f"checkpoint {path} does not exist")
        source = load_checkpoint_file(path)
    if isinstance(source, Mapping) and isinstance(source.get("state_dict"), Mapping):
        stored = source.get(CHECKPOINT_ARCHITECTURE_KEY)
        source = source["state_dict"]
        if isinstance(stored, str) and not any(key.endswith(TAG_KEY) for key in source):
            # A network that carried no tag buffer yet: the task wrote its tag beside it.
            source = {**source, f"model.{TAG_KEY}": encode_tag(stored)}
    if not isinstance(source, Mapping):
        raise ModelError(f"expected a state dict, got {type(source).__name__}")
    # torch.compile wraps modules as `_orig_mod`; its keys are otherwise the module's own.
    return {key.replace("_orig_mod.", ""): value for key, value in source.items()}


def load_checkpoint_file(path: Path, *, mmap: bool = False) -> object:
    """A checkpoint's contents, read as data: torch's restricted unpickler only (tensors,
    containers, numbers, strings), never the full one, so a file whose pickle names a Python
    callable (``os.system``, a class to build) is refused instead of run. The project's own
    checkpoints need nothing more. ``mmap`` leaves the tensors on disk (a cheap check)."""
    try:
        with warnings.catch_warnings():
            # A pickle of another protocol than torch's (a raw pickle.dumps) makes torch warn
            # before the refusal below: the refusal is the one line said.
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError:
        raise UnsafeCheckpoint(f"checkpoint {path} {CHECKPOINT_NOT_DATA}") from None
    except (RuntimeError, EOFError, OSError, ValueError, KeyError) as error:
        first_line = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ModelError(f"checkpoint {path} is not readable: {first_line}") from None


def _outermost_tag(state: Mapping[str, object]) -> tuple[str, str] | None:
    """(prefix, tag) of the shortest-prefixed architecture tag in a state dict."""
    tagged = [
        (key[: -len(TAG_KEY)], decode_tag(value))
        for key, value in state.items()
        if key.endswith(TAG_KEY) and decode_tag(value) is not None
    ]
    return min(tagged, key=lambda item: len(item[0])) if tagged else None


def _shapes_under(state: Mapping[str, object], prefix: str) -> dict[str, tuple[int, ...]]:
    return {
        key[len(prefix) :]: tuple(value.shape)
        for key, value in state.items()
        if key.startswith(prefix) and isinstance(value, torch.Tensor)
    }


def _infer_untagged(state: Mapping[str, object]) -> str | None:
    """Recognise an untagged state dict of a thesis CNN (or a CNN-LSTM on one) by its shapes."""
    anchor = "features.0.weight"
    prefixes = {key[: -len(anchor)] for key in state if key.endswith(anchor)}
    for prefix in sorted(prefixes, key=len):
        shapes = _shapes_under(state, prefix)
        # Parameters only: the scaling buffers are there in new weights, absent in old ones.
        shapes = {k: v for k, v in shapes.items() if not k.startswith("output_scaling.")}
        for spec in THESIS_SPECS.values():
            with torch.device("meta"):
                expected = {k: tuple(v.shape) for k, v in StereoCNN(spec).named_parameters()}
            if shapes == expected:
                owner = prefix.removesuffix("cnn.")
                hh = state.get(f"{owner}head.axes.x.lstm.weight_hh")
                if prefix.endswith("cnn.") and isinstance(hh, torch.Tensor):
                    return f"cnn_lstm[{spec.architecture},h{hh.shape[1]},t{THESIS_SEQUENCE_LENGTH}]"
                return spec.architecture
    return None


def architecture_of(source: StateSource) -> str:
    """The architecture tag of a state dict or checkpoint: its stored tag, else the thesis
    architecture its shapes match, else ``"unknown"``."""
    state = read_state_dict(source)
    found = _outermost_tag(state)
    if found is not None:
        return found[1]
    return _infer_untagged(state) or "unknown"


def _prefix_for(module: nn.Module, state: Mapping[str, object]) -> str | None:
    anchor = next(iter(dict(module.named_parameters())))  # e.g. "features.0.weight"
    prefixes = [key[: -len(anchor)] for key in state if key.endswith(anchor)]
    # "model." for a Lightning checkpoint, "model.cnn." for the CNN inside a CNN-LSTM's;
    # the shortest match is the outermost copy of the module.
    return min(prefixes, key=len) if prefixes else None


def load_weights(module: StereoCNN | CNNLSTM, source: StateSource, assign: bool = False) -> None:
    """Load weights into ``module`` after checking they are of its architecture. ``assign``
    takes the tensors themselves (for a module built on the meta device)."""
    state = read_state_dict(source)
    prefix = _prefix_for(module, state)
    if prefix is None:
        raise ArchitectureMismatch(
            f"weights are for {architecture_of(state)}, this network is {module.architecture}"
        )
    own = {key[len(prefix) :]: value for key, value in state.items() if key.startswith(prefix)}
    if TAG_KEY not in own:  # weights saved before tags, or by other code
        own[TAG_KEY] = encode_tag(_infer_untagged(own) or "unknown")
        if isinstance(module, CNNLSTM) and f"cnn.{TAG_KEY}" not in own:
            own[f"cnn.{TAG_KEY}"] = encode_tag(module.cnn.architecture)
    fill_missing_scaling(module, own)  # weights from before the target scaling: metres
    # The tag is checked before any tensor is copied: a mismatch leaves the module untouched.
    module.load_state_dict(own, strict=True, assign=assign)


load_cnn_weights = load_weights


_CNN_TAG = re.compile(r"(?P<name>[a-z_]+)@(?P<c>\d+)x(?P<h>\d+)x(?P<w>\d+)$")
_CNN_LSTM_TAG = re.compile(
    r"cnn_lstm\[(?P<cnn>[^,\]]+),h(?P<hidden>\d+),t(?P<steps>\d+)\](?P<sigma>\+sigma)?$"
)


POSE_HEADS = ("+attitude", "+attitude@ray", "+sigma")  # PoseCNN tag suffixes (models/pose.py)


def build_from_architecture(tag: str, negative_slope: float = KERAS_LEAKY_SLOPE) -> nn.Module:
    """An untrained network of the architecture a tag names (the inverse of ``.architecture``)."""
    if match := _CNN_LSTM_TAG.match(tag):
        cnn = build_from_architecture(match["cnn"], negative_slope)
        hidden, steps = int(match["hidden"]), int(match["steps"])
        return CNNLSTM(cnn, hidden, steps, uncertainty=bool(match["sigma"]))
    if tag.endswith(POSE_HEADS):
        from stereo_lightning.models.pose import ALLOCENTRIC_TAG, PoseCNN

        sigma = tag.endswith("+sigma")
        base = tag.removesuffix("+sigma")
        allocentric = base.endswith(ALLOCENTRIC_TAG)
        base = base.removesuffix(ALLOCENTRIC_TAG)
        attitude = allocentric or base.endswith("+attitude")
        base = base.removesuffix("+attitude")
        cnn = build_from_architecture(base, negative_slope)
        return PoseCNN(cnn, attitude, sigma, allocentric)
    if match := _CNN_TAG.match(tag):
        size = (int(match["c"]), int(match["h"]), int(match["w"]))
        return build_cnn(match["name"], input_size=size, negative_slope=negative_slope)
    from stereo_lightning.models.keypoint import build_from_tag as build_keypoint_net

    if (network := build_keypoint_net(tag)) is not None:
        return network
    raise UnknownArchitecture(f"cannot build architecture {tag!r}")


def load_model(source: StateSource, negative_slope: float = KERAS_LEAKY_SLOPE) -> nn.Module:
    """The trained network a checkpoint holds, rebuilt from its architecture tag, in eval mode."""
    state = read_state_dict(source)
    architecture = architecture_of(state)
    if architecture == "unknown":
        raise ArchitectureMismatch("these weights are of no architecture this project builds")
    with torch.device("meta"):  # no random init of weights that are about to be replaced
        model = build_from_architecture(architecture, negative_slope)
    load_weights(model, state, assign=True)
    return model.eval()
