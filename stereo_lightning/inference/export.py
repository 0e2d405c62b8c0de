"""ONNX export of any network of the registry (CNNs, CNN-LSTMs, the key-point network),
checked against PyTorch.

Uses the TorchScript-based exporter (``dynamo=False``): torch 2.13's default dynamo exporter
needs the ``onnxscript`` package, which this environment does not install. Opset 17; the
batch dimension stays dynamic; the architecture tag is written to the model's metadata
(``architecture``), so a deployed file still says what it is.

    python -m stereo_lightning.inference.export CHECKPOINT OUT.onnx [--opset 17] [--overwrite]
        [--inference-form]

``--inference-form`` exports the CNN with its up-sampling folded into the next conv (see
``fast_cnn``): the same function, fewer operations. A pose network (``PoseCNN``) is exported
with named outputs ``position`` (N, 3) metres, ``rotation`` (N, 3, 3) body → world and
``sigma_m`` (N, 3) metres, those it has. The key-point network takes ``images`` (N, 3, H, W),
one image per row (a pair is two rows), and gives ``heat_logits`` and ``offsets``.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from stereo_lightning.console import program
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.inference.fast_cnn import inference_cnn
from stereo_lightning.models.cnn_lstm import CNNLSTM
from stereo_lightning.models.errors import ModelError
from stereo_lightning.models.keypoint import KeypointNet
from stereo_lightning.models.pose import PoseCNN
from stereo_lightning.output_guard import refuse_destructive_output

DEFAULT_OPSET = 17
INPUT_NAME, OUTPUT_NAME = "difference_images", "position"
POSE_OUTPUTS = ("position", "rotation", "sigma_m")  # what a PoseCNN's graph gives, in order
# The key-point network sees one image at a time (a pair is two rows of the batch) and gives
# heat-map logits and offsets; the geometry after it (keypoints.estimator) stays in numpy.
KEYPOINT_INPUT, KEYPOINT_OUTPUTS = "images", ("heat_logits", "offsets")


def input_name(model: nn.Module) -> str:
    return KEYPOINT_INPUT if isinstance(model, KeypointNet) else INPUT_NAME


def has_pose_heads(model: nn.Module) -> bool:
    """A PoseCNN, or a CNN-LSTM with attitude or σ."""
    return isinstance(model, PoseCNN) or (
        isinstance(model, CNNLSTM) and (model.attitude or model.uncertainty)
    )


class PoseOutputs(nn.Module):
    """A pose network (PoseCNN, or a CNN-LSTM with pose heads) as a caller wants it:
    ``position`` (N, 3) metres, ``rotation`` (N, 3, 3) body → world, ``sigma_m`` (N, 3)
    metres (those the network has), as named outputs."""

    def __init__(self, pose: PoseCNN | CNNLSTM):
        super().__init__()
        self.pose = pose
        self.input_size = pose.input_size
        self.architecture = pose.architecture
        self.names = [n for n, has in zip(POSE_OUTPUTS, (True, pose.attitude, pose.uncertainty),
                                          strict=True) if has]  # fmt: skip

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        parts = self.pose.split(self.pose(x))
        outputs = [parts["position"]]
        if "rotation" in parts:
            outputs.append(parts["rotation"])
        if "log_sigma" in parts:
            outputs.append(self.pose.sigma_metres(parts["log_sigma"]))
        return tuple(outputs)


class ExportError(ModelError):
    """The exported graph is missing, would overwrite a file, or disagrees with PyTorch."""


def example_input(model: nn.Module, batch: int = 1, seed: int = 0) -> torch.Tensor:
    """A random input of the shape the model takes: (B, C, H, W) or (B, T, C, H, W)."""
    generator = torch.Generator().manual_seed(seed)
    return torch.rand((batch, *model.input_size), generator=generator)


def export_onnx(
    model: nn.Module,
    path: str | os.PathLike,
    *,
    opset: int = DEFAULT_OPSET,
    overwrite: bool = False,
) -> Path:
    """Write ``model`` as ONNX to ``path`` (via a temporary name, so a failed export leaves no
    partial file and an existing one untouched unless ``overwrite``)."""

    path = Path(path)
    if path.exists() and not overwrite:
        raise ExportError(f"{path} exists; pass overwrite=True (--overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    if has_pose_heads(model):
        model = PoseOutputs(model)
    model = model.eval()
    outputs = model.names if isinstance(model, PoseOutputs) else [OUTPUT_NAME]
    if isinstance(model, KeypointNet):
        outputs = list(KEYPOINT_OUTPUTS)
    try:
        _write_onnx(model, partial, opset, outputs)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)  # a full disk or a failed check leaves nothing behind
    return path


def _write_onnx(model: nn.Module, partial: Path, opset: int, outputs: list[str]) -> None:
    import onnx

    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notice
        torch.onnx.export(
            model,
            (example_input(model),),
            str(partial),
            dynamo=False,
            opset_version=opset,
            input_names=[input_name(model)],
            output_names=outputs,
            dynamic_axes={
                input_name(model): {0: "batch"},
                **{name: {0: "batch"} for name in outputs},
            },
        )
    graph = onnx.load(str(partial))
    onnx.checker.check_model(graph)
    entry = graph.metadata_props.add()
    entry.key, entry.value = "architecture", model.architecture
    onnx.save(graph, str(partial))


def onnx_architecture(path: str | os.PathLike) -> str | None:
    import onnx

    props = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    return props.get("architecture")


def max_difference_to_torch(
    model: nn.Module, path: str | os.PathLike, batch: int = 2, seed: int = 1
) -> float:
    """Largest |ONNX − PyTorch| over one random batch and every output, in the outputs'
    units (metres; a PoseCNN's rotation matrix is unitless)."""
    import onnxruntime

    if has_pose_heads(model):
        model = PoseOutputs(model)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = example_input(model, batch, seed)
    onnx_outputs = session.run(None, {input_name(model): x.numpy()})
    with torch.no_grad():
        torch_outputs = model.eval()(x)
    if isinstance(torch_outputs, torch.Tensor):
        torch_outputs = (torch_outputs,)
    pairs = zip(onnx_outputs, torch_outputs, strict=True)
    return max(float(np.max(np.abs(o - t.numpy()))) for o, t in pairs)


def export_and_check(
    model: nn.Module,
    path: str | os.PathLike,
    *,
    opset: int = DEFAULT_OPSET,
    overwrite: bool = False,
    atol: float = 1e-4,
) -> float:
    path = export_onnx(model, path, opset=opset, overwrite=overwrite)
    difference = max_difference_to_torch(model, path)
    if not difference <= atol:
        raise ExportError(f"{path}: ONNX output differs from PyTorch by {difference:.3g} > {atol}")
    return difference


def with_inference_cnn(model: nn.Module) -> nn.Module:
    """``model`` (a CNN, a PoseCNN or a CNN-LSTM) with its CNN in the folded inference form."""
    if isinstance(model, CNNLSTM | PoseCNN):
        model = copy.copy(model)  # shares the head; only the CNN is replaced
        model._modules = dict(model._modules)
        model.cnn = with_inference_cnn(model.cnn)  # a CNN-LSTM's CNN may be a PoseCNN
        return model
    return inference_cnn(model)


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    from stereo_lightning.models.registry import load_model

    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.inference.export"),
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("checkpoint", help="Lightning checkpoint or state-dict file")
    parser.add_argument("out", help="where to write the .onnx file")
    parser.add_argument("--opset", type=int, default=DEFAULT_OPSET)
    parser.add_argument("--overwrite", action="store_true")
    parser.add_argument("--inference-form", action="store_true", help="fold up-sampling")
    args = parser.parse_args(argv)
    refuse_destructive_output(args.out, [args.checkpoint], what="out")
    model = load_model(args.checkpoint)
    if args.inference_form:
        model = with_inference_cnn(model)
    difference = export_and_check(model, args.out, opset=args.opset, overwrite=args.overwrite)
    print(f"{args.out}: {model.architecture}, max |ONNX − torch| = {difference:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
