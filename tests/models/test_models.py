"""The networks of docs/thesis.md §4: exact parameter counts, layer rules, input checks.

The 100M–450M-parameter CNNs are only ever built on the meta device here (no memory, no init).
"""

import pytest
import torch
from torch import nn

from stereo_lightning.models import (
    CNNLSTM,
    InputSizeMismatch,
    ModelError,
    build_cnn,
    build_cnn_lstm,
    count_parameters,
)
from stereo_lightning.models.cnn import (
    YOLO_STRIDED_STRIDES,
    feature_shapes,
    flatten_size,
)
from stereo_lightning.models.recurrent import KerasLSTM
from stereo_lightning.models.registry import cnn_spec

THESIS_CNNS = {
    # name: (parameters, flatten size, input size)
    "small": (447_613_795, 3_496_704, (3, 360, 640)),
    "medium": (100_353_923, 1_565_568, (3, 180, 320)),
    "large": (200_763_843, 1_565_568, (3, 180, 320)),
    "yolo": (5_281_579, 16 * 36 * 71, (3, 180, 320)),
    "yolo_strided": (48_939, 16, (3, 180, 320)),
}
HEAD_PARAMETERS = 50_386_959


def on_meta(build, *args, **kwargs):
    with torch.device("meta"):
        return build(*args, **kwargs)


@pytest.mark.parametrize("name", THESIS_CNNS)
def test_thesis_cnn_parameter_counts_and_sizes_are_exact(name):
    parameters, flatten, input_size = THESIS_CNNS[name]
    cnn = on_meta(build_cnn, name)
    assert count_parameters(cnn) == parameters
    assert flatten_size(cnn_spec(name)) == flatten
    assert cnn.input_size == input_size
    assert cnn.architecture == f"{name}@{input_size[0]}x{input_size[1]}x{input_size[2]}"


def test_yolo_feature_shapes_follow_appendix_a():
    shapes = feature_shapes(cnn_spec("yolo"))
    # after conv3, the first max-pool, the up-sampling, the second and third max-pools
    assert shapes[2] == (8, 174, 314)
    assert shapes[3] == (8, 87, 157)
    assert shapes[7] == (16, 162, 302)
    assert shapes[11] == (8, 78, 148)
    assert shapes[-1] == (16, 36, 71)


def test_yolo_strided_changes_only_strides_and_collapses_to_sixteen_features():
    yolo, strided = cnn_spec("yolo"), cnn_spec("yolo_strided")
    assert len(YOLO_STRIDED_STRIDES) == 12
    for a, b in zip(yolo.layers, strided.layers, strict=True):
        assert type(a) is type(b)
        if hasattr(a, "kernel"):
            assert (a.channels, a.kernel, a.padding) == (b.channels, b.kernel, b.padding)
    assert feature_shapes(strided)[-1] == (16, 1, 1)
    conv_params = lambda m: sum(  # noqa: E731
        p.numel()
        for layer in m.features
        if isinstance(layer, nn.Conv2d)
        for p in layer.parameters()
    )
    assert conv_params(on_meta(build_cnn, "yolo")) == conv_params(
        on_meta(build_cnn, "yolo_strided")
    )


@pytest.mark.parametrize("name", [*THESIS_CNNS, "tiny"])
def test_leaky_relu_everywhere_except_after_the_output_layer(name):
    cnn = on_meta(build_cnn, name)
    layers = [*cnn.features, *cnn.regressor]
    weighted = [i for i, layer in enumerate(layers) if isinstance(layer, nn.Conv2d | nn.Linear)]
    for i in weighted[:-1]:
        assert isinstance(layers[i + 1], nn.LeakyReLU)
        assert layers[i + 1].negative_slope == pytest.approx(0.3)  # Keras's default
    assert weighted[-1] == len(layers) - 1, "the 3-output layer is linear and last"
    assert layers[-1].out_features == 3
    for layer in layers:
        if isinstance(layer, nn.Upsample):
            assert layer.mode == "nearest" and layer.scale_factor == 2
        if isinstance(layer, nn.MaxPool2d):
            assert layer.kernel_size == 2


def test_yolo_forward_at_batch_one_and_one_line_error_for_a_wrong_size():
    cnn = build_cnn("yolo").eval()
    with torch.no_grad():
        assert cnn(torch.rand(1, 3, 180, 320)).shape == (1, 3)
    with pytest.raises(InputSizeMismatch) as error:
        cnn(torch.rand(1, 3, 90, 160))
    message = str(error.value)
    assert "\n" not in message
    assert "(N, 3, 180, 320)" in message and "(1, 3, 90, 160)" in message


def test_tiny_takes_a_configurable_input_size_and_refuses_one_too_small():
    cnn = build_cnn("tiny", input_size=(3, 72, 128))
    assert cnn(torch.rand(2, 3, 72, 128)).shape == (2, 3)
    assert not cnn.spec.from_thesis
    with pytest.raises(ModelError, match="too small"):
        build_cnn("tiny", input_size=(3, 4, 4))


def test_glorot_weights_and_zero_biases():
    cnn = build_cnn("tiny")
    first = cnn.features[0]
    limit = (6 / (first.in_channels * 9 + first.out_channels * 9)) ** 0.5
    assert first.weight.abs().max() <= limit
    assert torch.count_nonzero(first.bias) == 0


# ------------------------------------------------------------------ CNN-LSTM


def test_cnn_lstm_head_and_totals_are_exact():
    with torch.device("meta"):
        medium = CNNLSTM(build_cnn("medium"))
        yolo = CNNLSTM(build_cnn("yolo"))
        full_train = build_cnn_lstm("yolo_strided", "full_train")
    assert count_parameters(medium.head) == HEAD_PARAMETERS
    assert count_parameters(medium) == 150_740_882
    assert count_parameters(yolo) == 55_668_538
    assert count_parameters(full_train) == 50_435_898
    assert count_parameters(full_train, trainable_only=True) == 50_435_898


def test_transfer_variants_load_the_cnn_and_static_freezes_it():
    with torch.device("meta"):
        trained = build_cnn("yolo")
        static = build_cnn_lstm("yolo", "transfer_static", trained.state_dict())
        train = build_cnn_lstm("yolo", "transfer-train", trained.state_dict())
    assert count_parameters(static, trainable_only=True) == HEAD_PARAMETERS
    assert count_parameters(static) == 55_668_538
    assert count_parameters(train, trainable_only=True) == 55_668_538


def test_transfer_weights_are_the_trained_cnns():
    trained = build_cnn("tiny")
    model = build_cnn_lstm("tiny", "transfer_train", trained.state_dict(), hidden=8)
    for (name, a), b in zip(
        trained.state_dict().items(), model.cnn.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), name


def test_static_cnn_gets_no_gradient_but_the_head_does():
    trained = build_cnn("tiny")
    model = build_cnn_lstm("tiny", "transfer_static", trained.state_dict(), hidden=8)
    model(torch.rand(2, 4, 3, 36, 64)).sum().backward()
    assert all(p.grad is None for p in model.cnn.parameters())
    assert all(p.grad is not None for p in model.head.parameters())


def test_cnn_lstm_shapes_and_wrong_sequence_error():
    model = build_cnn_lstm("tiny", "full_train", hidden=16)
    assert model(torch.rand(3, 4, 3, 36, 64)).shape == (3, 3)
    with pytest.raises(InputSizeMismatch, match=r"\(B, 4, 3, 36, 64\)"):
        model(torch.rand(3, 5, 3, 36, 64))


def test_cnn_lstm_runs_the_cnn_on_every_frame_and_the_head_on_its_outputs():
    model = build_cnn_lstm("tiny", "full_train", hidden=16).eval()
    frames = torch.rand(2, 4, 3, 36, 64)
    with torch.no_grad():
        per_frame = torch.stack([model.cnn(frames[:, t]) for t in range(4)], dim=1)
        assert torch.allclose(model(frames), model.head(per_frame), atol=1e-6)
        # Each axis's LSTM sees only its own axis: changing y's inputs leaves x's branch alone.
        changed = per_frame.clone()
        changed[:, :, 1] += 1.0
        x_branch = model.head.axes["x"]
        assert torch.equal(x_branch(per_frame[:, :, :1]), x_branch(changed[:, :, :1]))


def test_the_recurrent_head_runs_in_fp32_under_bf16_autocast():
    """bf16 would round the per-frame metres the LSTMs read (16–32 m to 12.5 cm steps): the
    head answers under autocast as it does without, in fp32, and its gradients are fp32's."""
    torch.manual_seed(0)
    model = build_cnn_lstm("tiny", "full_train", hidden=16)
    per_frame = 16.0 + torch.rand(2, 4, 3)
    expected = model.head(per_frame)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        found = model.head(per_frame)
        bf16_input = model.head(per_frame.bfloat16())
        whole = model(torch.rand(2, 4, 3, 36, 64))
    assert found.dtype == torch.float32 and torch.equal(found, expected)
    assert bf16_input.dtype == torch.float32  # a bf16 CNN's output is read in fp32 too
    assert whole.dtype == torch.float32
    found.sum().backward()
    assert all(p.grad.dtype == torch.float32 for p in model.head.parameters())


def test_keras_lstm_matches_torch_lstm_with_one_bias():
    torch.manual_seed(0)
    ours = KerasLSTM(1, 12)
    reference = nn.LSTM(1, 12, batch_first=True)
    with torch.no_grad():
        reference.weight_ih_l0.copy_(ours.weight_ih)
        reference.weight_hh_l0.copy_(ours.weight_hh)
        reference.bias_ih_l0.copy_(ours.bias)
        reference.bias_hh_l0.zero_()
        sequence = torch.randn(5, 4, 1) * 3
        expected = reference(sequence)[0][:, -1]
        assert torch.allclose(ours(sequence), expected, atol=1e-6)


def test_keras_lstm_initialisation():
    lstm = KerasLSTM(1, 16)
    gram = lstm.weight_hh.T @ lstm.weight_hh
    assert torch.allclose(gram, torch.eye(16), atol=1e-5), "orthogonal recurrent kernel"
    assert torch.equal(lstm.bias[16:32], torch.ones(16)), "unit forget bias"
    assert torch.count_nonzero(lstm.bias[:16]) == 0
