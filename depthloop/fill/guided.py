"""The guided filler: measured disparity + mask + classical fills + distance + RGB -> a residual
on the nearest fill and a per-pixel Laplace scale (the expected absolute error).

Every frame is normalised by its own disparity unit (``frame_scale``: the median measured
disparity), so the network sees the same numbers on any dataset, resolution and camera, and
runs at the frame's native resolution (it is fully convolutional). Measured pixels are copied
back bit-exact, as in every fill.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage

from depthloop.fill.baselines import fill_background
from depthloop.fill.holes import fill_holes
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.network.checkpoint import LoadedModel

# input channels: measured / s (0 at holes), mask, nearest / s, background / s, distance, RGB
GUIDED_CHANNELS = 8
INITIAL_CHANNEL = 2  # the nearest fill: the residual is added to it
MIN_FRAME_SCALE_PX = 0.25  # a frame measured at ~0 px (all sky) still gets a usable unit
# distance to the nearest measured pixel as log1p(px) / 5: about 1 at 150 px, the widest
# borders of a 640 px frame
DISTANCE_NORM = 5.0
# the network's log Laplace scale (in frame units) is clamped: exp(-7) ~ 1e-3 of the frame's
# disparity, exp(3) = 20 times it; beyond that the NLL only chases outliers
LOG_SCALE_MIN, LOG_SCALE_MAX = -7.0, 3.0


def frame_scale(disparity: np.ndarray, valid: np.ndarray) -> float:
    """A frame's disparity unit: the median of its measured disparities, at least 0.25 px."""
    return max(float(np.median(disparity[valid])), MIN_FRAME_SCALE_PX)


def guided_input(
    disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray
) -> tuple[np.ndarray, float]:
    """The float32 (8, H, W) network input of a frame and its disparity unit (px).

    ``disparity`` float32 px, ``valid`` bool, ``rgb`` uint8 (H, W, 3), all the same size.
    """
    scale = np.float32(frame_scale(disparity, valid))
    # one distance transform gives both the nearest fill and the distance to the nearest
    # measurement (in pixels): the same values as fill_nearest, at half the cost
    distance, (rows, cols) = ndimage.distance_transform_edt(~valid, return_indices=True)
    nearest = disparity[rows, cols]
    distance = distance.astype(np.float32)
    background = fill_background(disparity, valid)
    channels = [
        np.where(valid, disparity, np.float32(0)) / scale,
        valid.astype(np.float32),
        nearest / scale,
        background / scale,
        np.log1p(distance) / np.float32(DISTANCE_NORM),
    ]
    rgb_channels = rgb.transpose(2, 0, 1).astype(np.float32) / np.float32(255.0)
    return np.concatenate([np.stack(channels), rgb_channels]).astype(np.float32), float(scale)


def guided_prediction(raw: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Network output (N, 2, H, W) -> disparity and log Laplace scale, both in frame units.

    Channel 0 is a residual on the nearest fill (input channel ``INITIAL_CHANNEL``), channel 1
    the log scale, clamped to [LOG_SCALE_MIN, LOG_SCALE_MAX].
    """
    disparity = x[:, INITIAL_CHANNEL : INITIAL_CHANNEL + 1] + raw[:, 0:1]
    log_scale = raw[:, 1:2].clamp(LOG_SCALE_MIN, LOG_SCALE_MAX)
    return disparity, log_scale


def confidence_from_scale(scale_px: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] of a Laplace scale b (the expected |error| in px): 1 / (1 + b)."""
    return (np.float32(1.0) / (np.float32(1.0) + scale_px)).astype(np.float32)


def guided_result(
    codes: np.ndarray, x: np.ndarray, raw: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's (filled codes, confidence) from its input ``x`` (8, H, W) and the network's
    raw output (2, H, W), whichever runtime produced it. Measured pixels keep their code
    bit-exact and confidence 1."""
    predicted, log_scale = guided_prediction(torch.from_numpy(raw[None]), torch.from_numpy(x[None]))
    predicted_px = np.maximum(predicted[0, 0].numpy() * np.float32(scale), 0)
    scale_px = np.exp(log_scale[0, 0].numpy()) * np.float32(scale)
    filled = fill_holes(codes, encode_disparity(predicted_px))
    confidence = np.where(codes > 0, np.float32(1.0), confidence_from_scale(scale_px))
    return filled, confidence.astype(np.float32)


def guided_fill(
    loaded: LoadedModel, codes: np.ndarray, rgb: np.ndarray, device: torch.device
) -> tuple[np.ndarray, np.ndarray]:
    """Fill one frame at its own resolution: (filled uint16 codes, float32 confidence)."""
    x, scale = guided_input(*decode_disparity(codes), rgb)
    batch = torch.from_numpy(x[None]).to(device)
    model = loaded.model.to(device)
    if device.type == "cpu":
        # channels_last runs the convolutions about 2x faster on CPU
        model = model.to(memory_format=torch.channels_last)
        batch = batch.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        raw = model(batch).float()[0].cpu().numpy()
    return guided_result(codes, x, raw, scale)
