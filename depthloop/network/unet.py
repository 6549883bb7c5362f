"""U-Net building blocks and the one UNet both networks are made of.

The RGB -> disparity network is ``UNet(in_channels=3)``; the completion network is
``UNet(in_channels=2)`` (disparity + validity mask) or ``UNet(in_channels=5)`` (plus RGB), usually
with ``separable=True``. Only ``nn.Module``s live here; checkpoints are in
``depthloop.network.checkpoint``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

# What the input channels mean, only to make the shape error say what to feed.
CHANNEL_MEANINGS = {
    2: "disparity + validity mask",
    3: "RGB",
    5: "disparity + validity mask + RGB",
}


def conv3x3(in_channels: int, out_channels: int, separable: bool = False) -> nn.Module:
    """Build a bias-free 3x3 conv (BatchNorm follows): dense, or depthwise 3x3 + pointwise 1x1."""
    if not separable:
        return nn.Conv2d(in_channels, out_channels, kernel_size=3, padding=1, bias=False)
    return nn.Sequential(
        nn.Conv2d(
            in_channels, in_channels, kernel_size=3, padding=1, groups=in_channels, bias=False
        ),
        nn.Conv2d(in_channels, out_channels, kernel_size=1, bias=False),
    )


class ConvBlock(nn.Sequential):
    """conv3x3 -> BatchNorm -> ReLU."""

    def __init__(self, in_channels: int, out_channels: int, separable: bool = False) -> None:
        super().__init__(
            conv3x3(in_channels, out_channels, separable),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )


class DoubleConv(nn.Sequential):
    """(conv3x3 -> BatchNorm -> ReLU) x 2."""

    def __init__(self, in_channels: int, out_channels: int, separable: bool = False) -> None:
        super().__init__(
            ConvBlock(in_channels, out_channels, separable),
            ConvBlock(out_channels, out_channels, separable),
        )


class Down(nn.Sequential):
    """maxpool 2 -> DoubleConv."""

    def __init__(self, in_channels: int, out_channels: int, separable: bool = False) -> None:
        super().__init__(nn.MaxPool2d(2), DoubleConv(in_channels, out_channels, separable))


class Up(nn.Module):
    """bilinear upsample x2 -> pad to the skip's size if it differs -> concat skip -> DoubleConv."""

    def __init__(
        self, in_channels: int, skip_channels: int, out_channels: int, separable: bool = False
    ) -> None:
        super().__init__()
        self.skip_channels = skip_channels  # the first skip_channels of the concatenation
        self.up = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False)
        self.conv = DoubleConv(in_channels + skip_channels, out_channels, separable)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.conv(torch.cat([skip, pad_to(self.up(x), skip)], dim=1))


def pad_to(x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    """``x`` zero-padded to ``skip``'s height and width, centred: odd skip sizes leave the
    upsampled map one pixel short."""
    diff_y = skip.shape[-2] - x.shape[-2]
    diff_x = skip.shape[-1] - x.shape[-1]
    if diff_y or diff_x:
        x = F.pad(x, [diff_x // 2, diff_x - diff_x // 2, diff_y // 2, diff_y - diff_y // 2])
    return x


class OutConv(nn.Conv2d):
    """1x1 conv to the output channels."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__(in_channels, out_channels, kernel_size=1)


class UNet(nn.Module):
    """Encoder/decoder with skip connections; widths base_width * 2**level, any input size.

    ``torch.onnx.export(..., opset_version=17, dynamo=False)`` traces one input size: the padding
    to a multiple of 2**depth is decided in Python, so export at the size you will run.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int = 1,
        base_width: int = 16,
        depth: int = 4,
        separable: bool = False,
    ) -> None:
        super().__init__()
        for name, value, least in (
            ("in_channels", in_channels, 1),
            ("out_channels", out_channels, 1),
            ("base_width", base_width, 1),
            ("depth", depth, 1),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ValueError(f"UNet {name} must be an int >= {least}, got {value!r}")
        self.in_channels = in_channels
        self.depth = depth
        widths = [base_width * 2**level for level in range(depth + 1)]
        self.inc = DoubleConv(in_channels, widths[0], separable)
        self.downs = nn.ModuleList(
            Down(widths[level], widths[level + 1], separable) for level in range(depth)
        )
        self.ups = nn.ModuleList(
            Up(widths[level + 1], widths[level], widths[level], separable)
            for level in reversed(range(depth))
        )
        self.outc = OutConv(widths[0], out_channels)

    def _check_input(self, x: torch.Tensor) -> None:
        if x.ndim != 4:
            raise ValueError(
                f"expected a 4-D batch (N, C, H, W), got shape {tuple(x.shape)}; "
                "add the batch dimension with x.unsqueeze(0)"
            )
        if x.shape[1] != self.in_channels:
            meaning = CHANNEL_MEANINGS.get(self.in_channels)
            what = f" ({meaning})" if meaning else ""
            raise ValueError(
                f"expected {self.in_channels} input channels{what}, got {x.shape[1]} "
                f"(input shape {tuple(x.shape)})"
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self._check_input(x)
        height, width = x.shape[-2], x.shape[-1]
        multiple = 2**self.depth
        # Replicate-pad bottom/right to a multiple of 2**depth so every pooling halves exactly.
        pad_y, pad_x = (-height) % multiple, (-width) % multiple
        if pad_y or pad_x:
            x = F.pad(x, [0, pad_x, 0, pad_y], mode="replicate")
        skips = [self.inc(x)]
        for down in self.downs:
            skips.append(down(skips[-1]))
        x = skips.pop()
        for up in self.ups:
            x = up(x, skips.pop())
        # Crop the padding back off so the output matches the input's size (only where there
        # is padding: an ONNX graph traced at a multiple of 2**depth then holds no Slice)
        if pad_y or pad_x:
            x = x[..., :height, :width]
        return self.outc(x)
