"""The guided filler's input encoding and output head, shared by its dataset and its filler.

Input: measured disparity, mask, the classical candidate fills (``depthloop.fill.candidates``),
distance, left band, RGB, every disparity normalised by the frame's own unit (``frame_scale``:
the median measured disparity), so the network sees the same numbers on any dataset,
resolution and camera. Output: per-pixel weights over the candidates, a bounded residual, and a
Laplace scale (the expected absolute error), read by ``guided_prediction``.
"""

from __future__ import annotations

import numpy as np
import torch

from depthloop.fill.candidates import CANDIDATES, candidate_fills, measured_values
from depthloop.stereo.holes import left_band

# input channels: measured / s (0 at holes), mask, the candidates / s, distance, left band, RGB
CANDIDATE_CHANNEL = 2  # first candidate channel

DISTANCE_CHANNEL = CANDIDATE_CHANNEL + len(CANDIDATES)  # log1p(px) / DISTANCE_NORM

GUIDED_CHANNELS = DISTANCE_CHANNEL + 2 + 3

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
    return max(float(np.median(measured_values(disparity, valid))), MIN_FRAME_SCALE_PX)


def guided_channels(
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray,
    candidates: np.ndarray,
    distance: np.ndarray,
    band: np.ndarray,
    scale: float,
) -> np.ndarray:
    """The float32 (GUIDED_CHANNELS, H, W) network input from a frame's pieces, all the same
    size (a frame, or every ``stride``-th pixel of one with the distance in those pixels)."""
    unit = np.float32(scale)
    # each channel written in place, in one pass where it can be: the same values as the
    # expressions in the comments, without a temporary per step
    x = np.empty((GUIDED_CHANNELS, *valid.shape), np.float32)
    np.divide(disparity, unit, out=x[0])  # where(valid, disparity, 0) / unit
    x[0].ravel()[np.flatnonzero(~valid)] = 0
    x[1] = valid
    np.divide(candidates, unit, out=x[CANDIDATE_CHANNEL:DISTANCE_CHANNEL])
    np.log1p(distance, out=x[DISTANCE_CHANNEL])  # log1p(distance) / DISTANCE_NORM
    x[DISTANCE_CHANNEL] /= np.float32(DISTANCE_NORM)
    x[DISTANCE_CHANNEL + 1] = band
    # float32(rgb) / 255 in one pass
    np.divide(rgb.transpose(2, 0, 1), np.float32(255.0), out=x[DISTANCE_CHANNEL + 2 :])
    return x


def guided_input(
    disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray
) -> tuple[np.ndarray, float]:
    """The float32 (GUIDED_CHANNELS, H, W) network input of a frame and its disparity unit (px).

    ``disparity`` float32 px, ``valid`` bool, ``rgb`` uint8 (H, W, 3), all the same size.
    """
    scale = frame_scale(disparity, valid)
    candidates, distance = candidate_fills(disparity, valid)
    x = guided_channels(disparity, valid, rgb, candidates, distance, left_band(valid), scale)
    return x, float(np.float32(scale))


def mixture_prediction(
    raw: torch.Tensor, candidates: torch.Tensor, residual_fraction: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Network output (N, GUIDED_OUTPUTS, ...) and the candidates (N, len(CANDIDATES), ...)
    in frame units -> disparity and log Laplace scale, both in frame units (N, 1, ...).

    The disparity is the softmax-weighted mixture of the candidates plus
    ``tanh(residual) * residual_fraction * spread``, ``spread`` the candidates' max - min at
    the pixel: where the classical fills agree the network cannot move away from them.
    """
    count = len(CANDIDATES)
    weights = torch.softmax(raw[:, :count], dim=1)
    disparity = (weights * candidates).sum(1, keepdim=True)
    if residual_fraction > 0:
        spread = candidates.amax(1, keepdim=True) - candidates.amin(1, keepdim=True)
        disparity = disparity + torch.tanh(raw[:, count : count + 1]) * residual_fraction * spread
    log_scale = raw[:, count + 1 : count + 2].clamp(LOG_SCALE_MIN, LOG_SCALE_MAX)
    return disparity, log_scale


def guided_prediction(
    raw: torch.Tensor, x: torch.Tensor, residual_fraction: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``mixture_prediction`` of the candidate channels of the network input ``x``."""
    candidates = x[:, CANDIDATE_CHANNEL:DISTANCE_CHANNEL]
    return mixture_prediction(raw, candidates, residual_fraction)
