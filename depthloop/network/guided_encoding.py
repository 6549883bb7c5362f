"""The guided filler's input encoding and output head, shared by its dataset and its filler.

Input: measured disparity, mask, the classical candidate fills, distance, left band, RGB, every
disparity normalised by the frame's own unit (``frame_scale``: the median measured disparity),
so the network sees the same numbers on any dataset, resolution and camera. Output: per-pixel
weights over the candidates, a bounded residual, and a Laplace scale (the expected absolute
error), read by ``guided_prediction``.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import torch

from depthloop.classical import hole_runs, runs_background, runs_interpolation
from depthloop.stereo.holes import left_band

# the classical fills the network mixes, in channel order: the nearest measurement (2-D), the
# farther of the row neighbours (occlusions), the farther of the column neighbours, and the
# linear interpolation between the row neighbours (slanted and textureless surfaces)
CANDIDATES = ("nearest", "background", "background_columns", "row_interpolation")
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


def nearest_measurement(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's nearest measured disparity and its distance (px) to it.

    OpenCV's labelled distance transform (5x5 Euclidean metric) is about 10x faster than
    SciPy's exact one at 2048x1024. It takes another measurement than ``fill_nearest`` at
    about 3 % of the hole pixels (near-ties), 0.02 px apart on average; its distance is
    within 1 px of the exact one.
    """
    holes = np.logical_not(valid).view(np.uint8)  # the transform measures the nonzero pixels
    distance, labels = cv2.distanceTransformWithLabels(
        holes, cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
    )
    # DIST_LABEL_PIXEL numbers the measured pixels 1, 2, ... in raster order
    label_index: np.ndarray = np.asarray(labels, np.int32)
    return measured_values(disparity, valid, first=0).take(label_index), np.asarray(
        distance, np.float32
    )


def measured_values(
    disparity: np.ndarray, valid: np.ndarray, first: float | None = None
) -> np.ndarray:
    """The measured disparities in raster order (``disparity[valid]``), after ``first`` if
    given. ``np.compress``: on scattered measurements (480x320, 58 % holes at random) 0.3
    against the boolean index's 1.1 ms; on a 2048x1024 street frame's long runs 3.6 against
    2.2 ms."""
    flat_valid = valid.ravel()
    if first is None:
        return np.compress(flat_valid, disparity.ravel())
    values = np.empty(np.count_nonzero(flat_valid) + 1, disparity.dtype)
    values[0] = first
    np.compress(flat_valid, disparity.ravel(), out=values[1:])
    return values


def _runs_fill(
    fill: np.ndarray,
    holes: np.ndarray,
    values: np.ndarray,
    length: np.ndarray,
    empty: np.ndarray,
    nearest: np.ndarray,
) -> None:
    """Write the hole values ``values`` (raster order of the flat indices ``holes``) into
    ``fill``; the holes of the runs (of ``length``) flagged ``empty`` take ``nearest``."""
    flat = fill.ravel()
    flat[holes] = values
    if empty.any():
        lines = holes[np.repeat(empty, length)]
        flat[lines] = nearest.ravel()[lines]


def _row_fills_at_holes(
    disparity: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(flat indices of the holes in raster order, the row background and the row
    interpolation at them, and the runs' length and empty flags) from the row runs."""
    holes = np.flatnonzero(~valid)  # raster order: the row runs' order
    length, before, after, empty = hole_runs(disparity, valid)
    background = runs_background(length, before, after)
    return holes, background, runs_interpolation(length, before, after), length, empty


def _column_background_at_holes(
    disparity: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(flat indices of the holes in column order, the column background at them, and the
    column runs' length and empty flags): the row runs of the transposed frame."""
    across_valid = np.ascontiguousarray(valid.T)
    length, before, after, empty = hole_runs(np.ascontiguousarray(disparity.T), across_valid)
    across_holes = np.flatnonzero(~across_valid)
    height, width = valid.shape
    column, row = np.divmod(across_holes, height)
    holes = row * width + column  # in the frame
    return holes, runs_background(length, before, after), length, empty


_SIDE_THREAD: tuple[int, ThreadPoolExecutor] | None = None  # (process id, its pool)


def _side_thread() -> ThreadPoolExecutor:
    """A one-thread pool of this process, made on first use; a forked child (a DataLoader
    worker) makes its own, as the parent's thread does not exist in it."""
    global _SIDE_THREAD
    if _SIDE_THREAD is None or _SIDE_THREAD[0] != os.getpid():
        _SIDE_THREAD = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="candidates"))
    return _SIDE_THREAD[1]


def candidate_fills(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``CANDIDATES`` fills of a frame, float32 (len(CANDIDATES), H, W) in px, and the
    distance (px) of every pixel to its nearest measurement.

    The classical functions' values bit for bit, computed at the holes only from the runs of
    holes along the rows (``depthloop.classical.hole_runs``; the columns as rows of the
    transposed frame): each run's two neighbours give both row fills, as
    ``background_from_sides`` and ``interpolation_from_sides`` compute them from
    ``line_sides``, without a scan of every pixel. The nearest measurement
    (``nearest_measurement``) fills lines without one.
    """
    # the nearest measurement in a second thread (OpenCV's transform releases the GIL) while
    # this one scans the runs: about 3 of the 12 ms at 480x320 (docs/speed.md)
    nearest_future = _side_thread().submit(nearest_measurement, disparity, valid)
    holes, background, interpolated, length, empty = _row_fills_at_holes(disparity, valid)
    column_holes, column_background, column_length, column_empty = _column_background_at_holes(
        disparity, valid
    )
    nearest, distance = nearest_future.result()
    fills = np.empty((len(CANDIDATES), *valid.shape), np.float32)
    fills[0] = nearest
    fills[1:] = disparity  # the measured pixels; every hole is written below
    _runs_fill(fills[1], holes, background, length, empty, nearest)
    _runs_fill(fills[2], column_holes, column_background, column_length, column_empty, nearest)
    _runs_fill(fills[3], holes, interpolated, length, empty, nearest)
    return fills, distance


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


def confidence_from_scale(scale_px: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] of a Laplace scale b (the expected |error| in px): 1 / (1 + b)."""
    return (np.float32(1.0) / (np.float32(1.0) + scale_px)).astype(np.float32)


def scale_from_confidence(confidence: np.ndarray) -> np.ndarray:
    """The expected |error| b in px that a confidence 1 / (1 + b) stands for."""
    return (np.float32(1.0) / np.maximum(confidence, np.float32(1e-6)) - 1).astype(np.float32)
