"""The inference form of a CNN (up-sampling folded into the next conv) gives the same outputs."""

import pytest
import torch
from torch import nn

from stereo_lightning.inference.fast_cnn import fold_upsample_into_conv, inference_cnn
from stereo_lightning.inference.runtime import TorchCNNRunner
from stereo_lightning.models import build_cnn


@pytest.mark.parametrize("kernel", [1, 3, 5, 7])
@pytest.mark.parametrize(("height", "width"), [(9, 14), (6, 5)])
def test_folded_conv_equals_upsample_then_conv(kernel, height, width):
    torch.manual_seed(kernel)
    conv = nn.Conv2d(4, 3, kernel, padding=kernel // 2)
    reference = nn.Sequential(nn.Upsample(scale_factor=2, mode="nearest"), conv)
    x = torch.randn(2, 4, height, width)
    with torch.no_grad():
        expected = reference(x)
        folded = fold_upsample_into_conv(conv)(x)
    assert folded.shape == expected.shape == (2, 3, 2 * height, 2 * width)
    torch.testing.assert_close(folded, expected, rtol=1e-5, atol=1e-5)


def test_yolo_inference_form_is_folded_and_equal_and_leaves_the_original_alone():
    torch.manual_seed(0)
    cnn = build_cnn("yolo").eval()
    fast = inference_cnn(cnn)
    assert any(isinstance(m, nn.PixelShuffle) for m in fast.modules())
    assert not any(isinstance(m, nn.Upsample) for m in fast.modules())
    assert any(isinstance(m, nn.Upsample) for m in cnn.modules()), "original untouched"
    x = torch.rand(1, 3, 180, 320)
    with torch.no_grad():
        torch.testing.assert_close(fast.features(x), cnn.features(x), rtol=1e-4, atol=1e-6)
        runner = TorchCNNRunner(cnn)
        torch.testing.assert_close(runner(x[0]), cnn(x)[0], rtol=1e-4, atol=1e-6)
    assert cnn.features[0].weight.is_contiguous(), "the runner does not change the caller's CNN"


def test_the_inference_form_is_not_loadable_as_the_architecture():
    from stereo_lightning.models import ArchitectureMismatch

    fast = inference_cnn(build_cnn("yolo"))
    with pytest.raises(ArchitectureMismatch, match=r"yolo@3x180x320\+folded"):
        build_cnn("yolo").load_state_dict(fast.state_dict())
    tiny = build_cnn("tiny")  # nothing to fold: the copy is the architecture itself
    build_cnn("tiny").load_state_dict(inference_cnn(tiny).state_dict())


def test_the_bf16_runner_is_close_to_fp32_and_keeps_metres_in_fp32():
    torch.manual_seed(0)
    cnn = build_cnn("tiny", input_size=(3, 36, 64)).eval()
    cnn.output_scaling.set_statistics([16.0, 0.0, 0.0], [2.3, 4.0, 3.0])
    image = torch.rand(3, 36, 64)
    exact = TorchCNNRunner(cnn, precision="fp32")(image)
    reduced_runner = TorchCNNRunner(cnn, precision="bf16")
    reduced = reduced_runner(image)
    assert reduced.dtype == torch.float32
    assert reduced_runner.cnn.regressor[-1].weight.dtype == torch.float32  # the last layer
    assert reduced_runner.cnn.features[0].weight.dtype == torch.bfloat16
    # bf16 keeps 8 bits of mantissa in the hidden layers: centimetres, not the ~6 cm step
    # that rounding a 16 m output to bf16 would cost.
    torch.testing.assert_close(reduced, exact, atol=0.05, rtol=0.0)
    assert not torch.equal(reduced, exact)
    with pytest.raises(ValueError, match="unknown CNN precision"):
        TorchCNNRunner(cnn, precision="fp16")
