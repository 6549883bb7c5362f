"""The guided filler's input encoding and output head, shared by its dataset and its filler.

Input: measured disparity, mask, the classical candidate fills, distance, left band, RGB, every
disparity normalised by the frame's own unit (``frame_scale``: the median measured disparity),
so the network sees the same numbers on any dataset, resolution and camera. Output: per-pixel
weights over the candidates, a bounded residual, and a Laplace scale (the expected absolute
error), read by ``guided_prediction``.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage

from depthloop.classical import fill_background, fill_row_interpolation

# the classical fills the network mixes, in channel order: the nearest measurement (2-D), the
# farther of the row neighbours (occlusions), the farther of the column neighbours, and the
# linear interpolation between the row neighbours (slanted and textureless surfaces)
CANDIDATES = ("nearest", "background", "background_columns", "row_interpolation")
# input channels: measured / s (0 at holes), mask, the candidates / s, distance, left band, RGB
CANDIDATE_CHANNEL = 2  # first candidate channel
GUIDED_CHANNELS = CANDIDATE_CHANNEL + len(CANDIDATES) + 2 + 3
# output channels: one weight logit per candidate, the residual, the log Laplace scale
GUIDED_OUTPUTS = len(CANDIDATES) + 2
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


def candidate_fills(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``CANDIDATES`` fills of a frame, float32 (len(CANDIDATES), H, W) in px, and the
    distance (px) of every pixel to its nearest measurement."""
    # one distance transform gives both the nearest fill and the distance to the nearest
    # measurement: the same values as fill_nearest, at half the cost
    distance, (rows, cols) = ndimage.distance_transform_edt(~valid, return_indices=True)
    fills = [
        disparity[rows, cols],
        fill_background(disparity, valid),
        fill_background(disparity, valid, axis=0),
        fill_row_interpolation(disparity, valid),
    ]
    return np.stack(fills).astype(np.float32), distance.astype(np.float32)


def guided_input(
    disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray
) -> tuple[np.ndarray, float]:
    """The float32 (GUIDED_CHANNELS, H, W) network input of a frame and its disparity unit (px).

    ``disparity`` float32 px, ``valid`` bool, ``rgb`` uint8 (H, W, 3), all the same size.
    """
    scale = np.float32(frame_scale(disparity, valid))
    candidates, distance = candidate_fills(disparity, valid)
    # holes with no measurement left of them on their row: the matcher's left-border band
    band = ~np.maximum.accumulate(valid, axis=1)
    channels = [
        (np.where(valid, disparity, np.float32(0)) / scale)[None],
        valid[None].astype(np.float32),
        candidates / scale,
        (np.log1p(distance) / np.float32(DISTANCE_NORM))[None],
        band[None].astype(np.float32),
        rgb.transpose(2, 0, 1).astype(np.float32) / np.float32(255.0),
    ]
    return np.concatenate(channels).astype(np.float32), float(scale)


def guided_prediction(
    raw: torch.Tensor, x: torch.Tensor, residual_fraction: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Network output (N, GUIDED_OUTPUTS, H, W) -> disparity and log Laplace scale, both in
    frame units (N, 1, H, W).

    The disparity is the softmax-weighted mixture of the candidate channels of ``x`` plus
    ``tanh(residual) * residual_fraction * spread``, ``spread`` the candidates' max - min at
    the pixel: where the classical fills agree the network cannot move away from them.
    """
    count = len(CANDIDATES)
    candidates = x[:, CANDIDATE_CHANNEL : CANDIDATE_CHANNEL + count]
    weights = torch.softmax(raw[:, :count], dim=1)
    disparity = (weights * candidates).sum(1, keepdim=True)
    if residual_fraction > 0:
        spread = candidates.amax(1, keepdim=True) - candidates.amin(1, keepdim=True)
        disparity = disparity + torch.tanh(raw[:, count : count + 1]) * residual_fraction * spread
    log_scale = raw[:, count + 1 : count + 2].clamp(LOG_SCALE_MIN, LOG_SCALE_MAX)
    return disparity, log_scale


def confidence_from_scale(scale_px: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] of a Laplace scale b (the expected |error| in px): 1 / (1 + b)."""
    return (np.float32(1.0) / (np.float32(1.0) + scale_px)).astype(np.float32)


def scale_from_confidence(confidence: np.ndarray) -> np.ndarray:
    """The expected |error| b in px that a confidence 1 / (1 + b) stands for."""
    return (np.float32(1.0) / np.maximum(confidence, np.float32(1e-6)) - 1).astype(np.float32)
