"""ONNX export of the networks, checked in onnxruntime against PyTorch."""

from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import pytest
import torch

from stereo_lightning.inference.export import (
    INPUT_NAME,
    ExportError,
    example_input,
    export_onnx,
    main,
    onnx_architecture,
)
from stereo_lightning.inference.runtime import OnnxCNNRunner
from stereo_lightning.models import build_cnn, build_cnn_lstm


def with_realistic_outputs(model):
    """Outputs of metres, not the ~1e-3 of a fresh init, so a tolerance means something."""
    cnn = model.cnn if hasattr(model, "cnn") else model
    with torch.no_grad():
        cnn.regressor[-1].bias.copy_(torch.tensor([15.0, 2.0, -1.0]))
        cnn.regressor[-1].weight.mul_(30.0)
        for branch in getattr(getattr(model, "head", None), "axes", {}).values():
            branch.readout.weight.mul_(20.0)
        if hasattr(model, "head"):
            model.head.mix.bias.copy_(torch.tensor([15.0, 2.0, -1.0]))
    return model.eval()


MODELS = {
    "tiny": lambda: build_cnn("tiny"),
    "yolo": lambda: build_cnn("yolo"),
    "cnn_lstm_tiny": lambda: build_cnn_lstm("tiny", "full_train", hidden=32),
}


@pytest.mark.parametrize("name", MODELS)
def test_onnx_matches_torch_at_several_batch_sizes(name, tmp_path):
    torch.manual_seed(0)
    model = with_realistic_outputs(MODELS[name]())
    path = export_onnx(model, tmp_path / f"{name}.onnx")
    assert onnx_architecture(path) == model.architecture
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for batch in (1, 3):
        x = example_input(model, batch, seed=batch)
        (onnx_out,) = session.run(None, {INPUT_NAME: x.numpy()})
        with torch.no_grad():
            expected = model(x).numpy()
        assert np.abs(expected).max() > 1.0
        np.testing.assert_allclose(onnx_out, expected, rtol=1e-5, atol=1e-4)


def test_onnx_runner_is_a_drop_in_cnn_runner(tmp_path):
    model = with_realistic_outputs(build_cnn("tiny"))
    path = export_onnx(model, tmp_path / "tiny.onnx")
    runner = OnnxCNNRunner(path, model.input_size, threads=1)
    image = example_input(model)[0]
    with torch.no_grad():
        np.testing.assert_allclose(runner(image).numpy(), model(image[None])[0], atol=1e-4)


def test_an_existing_file_is_never_overwritten_unasked(tmp_path):
    path = tmp_path / "model.onnx"
    path.write_bytes(b"keep me")
    with pytest.raises(ExportError, match="exists"):
        export_onnx(build_cnn("tiny"), path)
    assert path.read_bytes() == b"keep me"
    export_onnx(build_cnn("tiny"), path, overwrite=True)
    assert onnx_architecture(path) == "tiny@3x36x64"
    assert not list(tmp_path.glob("*.partial"))


def test_cli_exports_a_lightning_checkpoint_and_exits_2_on_bad_input(tmp_path, capsys):
    model = build_cnn("tiny")
    checkpoint = tmp_path / "last.ckpt"
    torch.save({"state_dict": {f"model.{k}": v for k, v in model.state_dict().items()}}, checkpoint)
    assert main([str(checkpoint), str(tmp_path / "out.onnx")]) == 0
    assert "tiny@3x36x64" in capsys.readouterr().out
    assert main([str(tmp_path / "missing.ckpt"), str(tmp_path / "x.onnx")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main([str(checkpoint), str(tmp_path / "out.onnx")]) == 2, "would overwrite"


def test_cli_inference_form_of_a_cnn_lstm_on_yolo_matches_the_checkpoint(tmp_path):
    torch.manual_seed(0)
    model = with_realistic_outputs(build_cnn_lstm("yolo", "full_train", hidden=16))
    checkpoint = tmp_path / "seq.ckpt"
    torch.save({"state_dict": {f"model.{k}": v for k, v in model.state_dict().items()}}, checkpoint)
    out = tmp_path / "seq.onnx"
    assert main([str(checkpoint), str(out), "--inference-form"]) == 0
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    x = example_input(model, 1)
    (onnx_out,) = session.run(None, {INPUT_NAME: x.numpy()})
    with torch.no_grad():
        np.testing.assert_allclose(onnx_out, model(x).numpy(), rtol=1e-5, atol=1e-4)
    assert any(node.op_type == "DepthToSpace" for node in onnx.load(out).graph.node)


def test_an_export_onto_a_full_disk_is_one_line_and_leaves_no_partial_file(
    tmp_path, monkeypatch, capsys
):
    import errno

    from stereo_lightning.inference.export import main as export_main
    from stereo_lightning.models import build_cnn

    checkpoint = tmp_path / "tiny.pt"
    torch.save(build_cnn("tiny", input_size=(3, 36, 64)).state_dict(), checkpoint)

    def full_disk(model, args, path, **kwargs):
        Path(path).write_bytes(b"half an ONNX graph")
        raise OSError(errno.ENOSPC, "No space left on device", path)

    monkeypatch.setattr(torch.onnx, "export", full_disk)
    out = tmp_path / "m.onnx"
    assert export_main([str(checkpoint), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: cannot write") and "No space left" in err and "\n" not in err
    assert list(tmp_path.iterdir()) == [checkpoint]
