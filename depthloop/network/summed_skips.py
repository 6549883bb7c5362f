"""The U-Net rewritten for inference without its decoder's concatenations: the same function,
fewer copies.

Each decoder block (``Up``) concatenates its skip with the upsampled features and convolves
the result. A convolution of a concatenation is the sum of the convolutions of its parts, so
the block's first conv + BatchNorm + ReLU becomes two convolutions (one over the skip, one over
the upsampled features, the BatchNorm folded into their weights) whose sum goes through the
ReLU. ONNX Runtime then runs the sum and the ReLU inside one of the two convolutions
(``OnnxSum``, and the batch axis ``depthloop.network.export`` names) and never copies the two
tensors into one: at 480x320 the guided filler's network ran 9 % faster and the completion
network's 13 % (docs/speed.md). Outputs agree with the original to float rounding (about
1e-7).

Inference only: the BatchNorm is folded with its running statistics, as ``eval()`` uses them.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch import nn

from depthloop.network.unet import ConvBlock, UNet, Up, pad_to


def _conv(weight: torch.Tensor, bias: torch.Tensor | None, groups: int = 1) -> nn.Conv2d:
    """A stride-1 convolution holding ``weight`` (out, in / groups, k, k) and ``bias``, padded
    to keep the size."""
    out_channels, group_channels, size, _ = weight.shape
    conv = nn.Conv2d(
        group_channels * groups,
        out_channels,
        kernel_size=size,
        padding=size // 2,
        groups=groups,
        bias=bias is not None,
    )
    conv.weight = nn.Parameter(weight.detach().clone())
    if bias is not None:
        conv.bias = nn.Parameter(bias.detach().clone())
    return conv


def _weight(module: nn.Module) -> torch.Tensor:
    """The weight of a U-Net convolution, checked to be one."""
    if not isinstance(module, nn.Conv2d):
        raise TypeError(f"expected a U-Net convolution (nn.Conv2d), found {type(module).__name__}")
    return module.weight


def _part(
    conv: nn.Module, channels: slice, scale: torch.Tensor, bias: torch.Tensor | None
) -> nn.Module:
    """The convolution ``conv`` (dense 3x3, or depthwise 3x3 + pointwise 1x1) over its input
    ``channels`` only, each output channel's weights times ``scale``, plus ``bias``."""
    if isinstance(conv, nn.Conv2d):  # dense
        return _conv(conv.weight[:, channels] * scale[:, None, None, None], bias)
    depthwise, pointwise = conv.get_submodule("0"), conv.get_submodule("1")
    spatial = _weight(depthwise)[channels]
    mixing = _weight(pointwise)[:, channels] * scale[:, None, None, None]
    return nn.Sequential(_conv(spatial, None, groups=len(spatial)), _conv(mixing, bias))


class SummedConvBlock(nn.Module):
    """A ``ConvBlock`` over ``cat([skip, up])`` as ReLU(conv_skip(skip) + conv_up(up)), its
    BatchNorm folded into the two convolutions (the shift as the skip side's bias)."""

    def __init__(self, block: ConvBlock, skip_channels: int) -> None:
        super().__init__()
        conv, norm = block[0], block[1]
        if not isinstance(norm, nn.BatchNorm2d) or norm.running_var is None:
            raise TypeError("expected a ConvBlock: conv3x3, BatchNorm2d with running stats, ReLU")
        assert norm.running_mean is not None  # kept with running_var
        with torch.no_grad():
            scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
            shift = norm.bias - norm.running_mean * scale
            self.skip = _part(conv, slice(0, skip_channels), scale, shift)
            self.up = _part(conv, slice(skip_channels, None), scale, None)

    def forward(self, skip: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
        return torch.relu(OnnxSum.apply(self.skip(skip), self.up(up)))


class OnnxSum(torch.autograd.Function):
    """``a + b``, exported as ONNX ``Sum``: ONNX Runtime's NCHWc layout fuses a ``Sum`` (and
    the ReLU after it) into the convolution that makes one of its inputs, while ``Add`` at
    opset 14 and later stays a separate pass over the tensor."""

    @staticmethod
    def forward(ctx: Any, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return a + b

    @staticmethod
    def symbolic(graph: Any, a: Any, b: Any) -> Any:
        return graph.op("Sum", a, b)


class SummedUp(nn.Module):
    """An ``Up`` block computed without the concatenation: upsample -> pad to the skip ->
    ``SummedConvBlock`` -> the block's second ConvBlock."""

    def __init__(self, block: nn.Module) -> None:
        super().__init__()
        first = block.conv[0] if isinstance(block, Up) else None
        if not isinstance(block, Up) or not isinstance(first, ConvBlock):
            raise TypeError(f"expected a U-Net Up block, found {type(block).__name__}")
        self.up = block.up
        self.first = SummedConvBlock(first, block.skip_channels)
        self.second = block.conv[1]

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.second(self.first(skip, pad_to(self.up(x), skip)))


def summed_skips(model: nn.Module) -> nn.Module:
    """An inference copy of ``model`` whose ``UNet`` decoder blocks are ``SummedUp``; any
    other module comes back as an unchanged copy."""
    copied = copy.deepcopy(model).eval()
    if isinstance(copied, UNet):
        copied.ups = nn.ModuleList(SummedUp(block) for block in copied.ups)
    return copied
