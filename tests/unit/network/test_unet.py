"""Shape, gradient, memory-format and export tests for the U-Net on tiny tensors."""

from __future__ import annotations

import io
from typing import Any

import pytest
import torch
from torch import nn

from depthloop.network.unet import ConvBlock, DoubleConv, Down, OutConv, UNet, Up

torch.set_num_threads(1)


def randomize_batchnorm(model: nn.Module, seed: int = 0) -> nn.Module:
    """Give every BatchNorm non-trivial running stats and affine values, so eval mode is tested."""
    generator = torch.Generator().manual_seed(seed)
    for module in model.modules():
        if isinstance(module, nn.BatchNorm2d):
            size = module.num_features
            assert module.running_mean is not None and module.running_var is not None
            module.running_mean.copy_(torch.randn(size, generator=generator) * 0.1)
            module.running_var.copy_(torch.rand(size, generator=generator) + 0.5)
            module.weight.data.copy_(torch.rand(size, generator=generator) + 0.5)
            module.bias.data.copy_(torch.randn(size, generator=generator) * 0.1)
    return model


def count_parameters(model: nn.Module) -> int:
    return sum(parameter.numel() for parameter in model.parameters())


@pytest.mark.parametrize("separable", [False, True])
@pytest.mark.parametrize("depth", [1, 2, 4])
@pytest.mark.parametrize("height,width", [(23, 37), (48, 64), (5, 3)])
def test_output_has_input_size(separable: bool, depth: int, height: int, width: int) -> None:
    model = UNet(in_channels=2, out_channels=1, base_width=4, depth=depth, separable=separable)
    output = model.eval()(torch.randn(2, 2, height, width))
    assert output.shape == (2, 1, height, width)


def test_out_channels_and_widths_follow_base_width() -> None:
    model = UNet(in_channels=3, out_channels=2, base_width=4, depth=3)
    assert model(torch.randn(1, 3, 16, 16)).shape == (1, 2, 16, 16)
    # The deepest encoder level is base_width * 2**depth wide.
    deepest: Any = model.downs[-1]  # Down: pooling, then the DoubleConv of ConvBlocks
    assert deepest[1][1][0].out_channels == 4 * 2**3
    assert len(model.downs) == len(model.ups) == 3


def test_up_pads_to_odd_skip_and_keeps_matching_sizes() -> None:
    up = Up(in_channels=8, skip_channels=4, out_channels=4)
    assert up(torch.randn(1, 8, 3, 5), torch.randn(1, 4, 7, 11)).shape == (1, 4, 7, 11)
    assert up(torch.randn(1, 8, 3, 5), torch.randn(1, 4, 6, 10)).shape == (1, 4, 6, 10)


def test_blocks_follow_their_recipes() -> None:
    block = DoubleConv(3, 8)
    first: Any = block[0]
    assert [type(m) for m in first] == [nn.Conv2d, nn.BatchNorm2d, nn.ReLU]
    assert len(block) == 2 and isinstance(block[1], ConvBlock)
    assert isinstance(Down(3, 8)[0], nn.MaxPool2d)
    assert Down(3, 8)(torch.randn(1, 3, 9, 9)).shape == (1, 8, 4, 4)
    assert OutConv(8, 1).kernel_size == (1, 1)
    convolutions: Any = ConvBlock(4, 8, separable=True)[0]
    depthwise, pointwise = convolutions
    assert depthwise.groups == 4 and depthwise.kernel_size == (3, 3)
    assert pointwise.kernel_size == (1, 1) and pointwise.out_channels == 8


@pytest.mark.parametrize("separable", [False, True])
def test_backward_gives_finite_gradients_everywhere(separable: bool) -> None:
    torch.manual_seed(0)
    model = UNet(in_channels=3, base_width=4, depth=2, separable=separable).train()
    loss = model(torch.randn(2, 3, 19, 13)).square().mean()
    loss.backward()
    for name, parameter in model.named_parameters():
        assert parameter.grad is not None, name
        assert torch.isfinite(parameter.grad).all(), name
    grads = [parameter.grad for parameter in model.parameters() if parameter.grad is not None]
    assert any(grad.abs().sum() > 0 for grad in grads)


@pytest.mark.parametrize("separable", [False, True])
def test_channels_last_matches_contiguous(separable: bool) -> None:
    torch.manual_seed(0)
    model = randomize_batchnorm(UNet(in_channels=2, base_width=4, depth=3, separable=separable))
    model.eval()
    batch = torch.randn(2, 2, 23, 37)
    with torch.no_grad():
        expected = model(batch)
        # Module.to takes memory_format (torch's docs); its type stubs do not list it
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        actual = model(batch.contiguous(memory_format=torch.channels_last))
    assert actual.shape == expected.shape
    torch.testing.assert_close(actual, expected, rtol=1e-4, atol=1e-5)


def test_separable_has_far_fewer_parameters() -> None:
    dense = count_parameters(UNet(in_channels=2, base_width=16, depth=4))
    separable = count_parameters(UNet(in_channels=2, base_width=16, depth=4, separable=True))
    assert separable < 0.2 * dense


def test_wrong_channel_count_says_what_to_feed() -> None:
    with pytest.raises(ValueError, match=r"expected 3 input channels \(RGB\), got 4"):
        UNet(in_channels=3, base_width=4, depth=2)(torch.randn(1, 4, 8, 8))
    with pytest.raises(ValueError, match=r"expected 2 input channels \(disparity \+ validity"):
        UNet(in_channels=2, base_width=4, depth=2)(torch.randn(1, 3, 8, 8))


def test_missing_batch_dimension_says_how_to_fix() -> None:
    with pytest.raises(ValueError, match=r"4-D batch.*unsqueeze\(0\)"):
        UNet(in_channels=3, base_width=4, depth=2)(torch.randn(3, 8, 8))


@pytest.mark.parametrize("kwargs", [{"depth": 0}, {"base_width": 0}, {"in_channels": 2.0}])
def test_invalid_constructor_args_are_rejected(kwargs: dict) -> None:
    args = {"in_channels": 2, "base_width": 4, "depth": 2} | kwargs
    with pytest.raises(ValueError, match="must be an int"):
        UNet(**args)


# The TorchScript exporter (the dynamo one needs onnxscript) warns that it is deprecated and that
# the padding decisions are traced as constants; both are expected for a fixed-size export.
@pytest.mark.filterwarnings("ignore::torch.jit.TracerWarning")
@pytest.mark.filterwarnings("ignore:You are using the legacy TorchScript:DeprecationWarning")
@pytest.mark.filterwarnings("ignore:The feature will be removed:DeprecationWarning")
@pytest.mark.parametrize("separable", [False, True])
def test_onnx_export_matches_torch(separable: bool) -> None:
    pytest.importorskip("onnx")
    onnxruntime = pytest.importorskip("onnxruntime")
    torch.manual_seed(0)
    model = randomize_batchnorm(UNet(in_channels=2, base_width=4, depth=3, separable=separable))
    model.eval()
    batch = torch.randn(1, 2, 23, 37)
    buffer = io.BytesIO()
    torch.onnx.export(
        model,
        (batch,),
        buffer,  # type: ignore[arg-type]  # a file object, as torch's docs allow
        opset_version=17,
        dynamo=False,
        input_names=["x"],
        output_names=["y"],
    )
    session = onnxruntime.InferenceSession(buffer.getvalue(), providers=["CPUExecutionProvider"])
    (exported,) = session.run(None, {"x": batch.numpy()})
    with torch.no_grad():
        expected = model(batch).numpy()
    assert exported.shape == expected.shape == (1, 1, 23, 37)
    assert abs(exported - expected).max() < 1e-4
