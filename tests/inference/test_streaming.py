"""The live predictors give the batch model's answers, frame by frame."""

import numpy as np
import pytest
import torch

from stereo_lightning.inference.pair import PairPredictor
from stereo_lightning.inference.streaming import StreamingCNNLSTM
from stereo_lightning.models import InputSizeMismatch, build_cnn, build_cnn_lstm
from stereo_lightning.models.preprocessing import network_input

FRAMES = 9
# 1e-5 m, plus fp32's own precision at these magnitudes (outputs of up to ~10 m): the batch
# model runs the CNN on many frames at once, the stream on one, and oneDNN's kernels for the
# two batch sizes sum in different orders (seen: 1.05e-5 at 5.2 m once under heavy load).
SAME = {"rtol": 2e-6, "atol": 1e-5}


@pytest.fixture(scope="module")
def model():
    """A small CNN-LSTM whose outputs and LSTM inputs are of realistic size (metres), so that
    the gates are far from their zero-input values and a wrong state would show."""
    torch.manual_seed(0)
    model = build_cnn_lstm("tiny", "full_train", hidden=48).eval()
    with torch.no_grad():
        model.cnn.regressor[-1].bias.copy_(torch.tensor([15.0, 2.0, -1.0]))
        model.cnn.regressor[-1].weight.mul_(30.0)  # frame-to-frame variation of ~0.1–1 m
        for branch in model.head.axes.values():
            branch.readout.weight.mul_(20.0)
    # Trained networks end in their targets' de-standardisation: the stream must apply it too.
    # Outputs stay of realistic size: the CNN's bias above becomes the scaling's mean.
    model.cnn.output_scaling.set_statistics([0.0, 0.0, 0.0], [1.5, 1.2, 1.1])
    model.head.output_scaling.set_statistics([1.0, 0.5, -1.0], [0.8, 0.6, 0.7])
    return model


@pytest.fixture(scope="module")
def frames():
    return torch.rand(FRAMES, 3, 36, 64, generator=torch.Generator().manual_seed(1))


def batch_answers(model, frames):
    with torch.no_grad():
        windows = torch.stack([frames[t - 3 : t + 1] for t in range(3, len(frames))])
        return model(windows).numpy()


@pytest.mark.parametrize("products", ["onnxruntime", "torch"])
@pytest.mark.parametrize("mode", ["pipelined", "window"])
@pytest.mark.parametrize("prepare_between_frames", [True, False])
def test_stream_equals_the_batch_model(model, frames, mode, prepare_between_frames, products):
    stream = StreamingCNNLSTM(model, mode=mode, products=products)
    outputs = []
    for frame in frames:
        outputs.append(stream.push(frame))
        if prepare_between_frames:
            stream.prepare()
    assert all(output is None for output in outputs[:3]), "no answer before 4 frames"
    expected = batch_answers(model, frames)
    assert np.abs(expected).max() > 1.0, "the test model's outputs are not trivially small"
    np.testing.assert_allclose(np.stack(outputs[3:]), expected, **SAME)


@pytest.mark.parametrize("prepare_between_frames", [True, False])
def test_overlapped_stream_equals_the_batch_model(model, frames, prepare_between_frames):
    with StreamingCNNLSTM(model, overlap=True) as stream:
        outputs = []
        for frame in frames:
            outputs.append(stream.push(frame))
            if prepare_between_frames:
                stream.prepare()
        assert stream._worker is not None
    assert stream._worker is None, "closed on leaving the block"
    np.testing.assert_allclose(np.stack(outputs[3:]), batch_answers(model, frames), **SAME)


def test_the_stream_caches_cnn_outputs_and_runs_the_cnn_once_per_frame(model, frames):
    calls = []

    def counting_cnn(image):
        calls.append(1)
        with torch.no_grad():
            return model.cnn(torch.as_tensor(image)[None])[0]

    stream = StreamingCNNLSTM(model, cnn_runner=counting_cnn)
    for frame in frames:
        stream.push(frame)
    assert len(calls) == FRAMES
    assert len(stream.recent_positions) == 4


def test_reset_starts_a_new_stream(model, frames):
    stream = StreamingCNNLSTM(model)
    for frame in frames[:6]:
        stream.push(frame)
    stream.reset()
    outputs = [stream.push(frame) for frame in frames[5:]]
    assert outputs[:3] == [None, None, None]
    np.testing.assert_allclose(outputs[3], batch_answers(model, frames[5:])[0], **SAME)


@pytest.mark.parametrize(("products", "precision"), [("torch", "bf16"), ("onnxruntime", "int8")])
def test_reduced_precision_is_close_and_not_exact(model, frames, products, precision):
    exact = StreamingCNNLSTM(model, precision="fp32")
    reduced = StreamingCNNLSTM(model, precision=precision, products=products)
    a = np.stack([exact.push(f) for f in frames][3:])
    b = np.stack([reduced.push(f) for f in frames][3:])
    assert 0 < np.abs(a - b).max() < 0.05 * np.abs(a).max()


def test_bf16_weights_replace_the_fp32_ones(model):
    reduced = StreamingCNNLSTM(model, precision="bf16", products="torch")
    assert reduced._recurrent_product.weights.dtype == torch.bfloat16


def test_bad_options_and_frames_fail_in_one_line(model):
    with pytest.raises(ValueError, match="unknown streaming mode"):
        StreamingCNNLSTM(model, mode="batch")
    with pytest.raises(ValueError, match="unknown precision"):
        StreamingCNNLSTM(model, precision="int4")
    with pytest.raises(ValueError, match="unknown products backend"):
        StreamingCNNLSTM(model, products="numpy")
    with pytest.raises(ValueError, match="int8 needs the onnxruntime products backend"):
        StreamingCNNLSTM(model, precision="int8", products="torch")
    with pytest.raises(ValueError, match="bf16 needs the torch products backend"):
        StreamingCNNLSTM(model, precision="bf16", products="onnxruntime")
    with pytest.raises(InputSizeMismatch, match=r"\(3, 36, 64\)"):
        StreamingCNNLSTM(model).push(torch.rand(3, 72, 128))


def stereo_pair(height=72, width=128, seed=2):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(2))


def test_push_pair_applies_the_training_preprocessing(model):
    left, right = stereo_pair()
    by_pair, by_image = StreamingCNNLSTM(model), StreamingCNNLSTM(model)
    for _ in range(4):
        a = by_pair.push_pair(left, right)
        b = by_image.push(network_input(left, right, 36, 64))
    np.testing.assert_array_equal(a, b)


def test_pair_predictor_gives_the_cnns_answer_for_any_image_size():
    cnn = build_cnn("tiny").eval()
    predictor = PairPredictor(cnn)
    for height, width in ((36, 64), (360, 640), (50, 77)):
        left, right = stereo_pair(height, width)
        with torch.no_grad():
            expected = cnn(torch.from_numpy(network_input(left, right, 36, 64))[None])[0]
        np.testing.assert_allclose(predictor(left, right), expected.numpy(), atol=1e-6)


def test_the_default_follows_the_cpu(model, monkeypatch):
    from stereo_lightning.machine import hardware

    monkeypatch.setenv(hardware.PRECISION_ENV, "bf16")
    stream = StreamingCNNLSTM(model)
    assert (stream.precision, stream.products, stream.cnn_precision) == (
        "int8", "onnxruntime", "bf16"
    )  # fmt: skip
    exact = StreamingCNNLSTM(model, precision="fp32")
    assert (exact.products, exact.cnn_precision) == ("onnxruntime", "fp32")
    mixed = StreamingCNNLSTM(model, precision="int8")
    assert (mixed.products, mixed.cnn_precision) == ("onnxruntime", "bf16")
    monkeypatch.setenv(hardware.PRECISION_ENV, "fp32")
    assert StreamingCNNLSTM(model).precision == "fp32"
