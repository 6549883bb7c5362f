"""The guided filler: measured disparity + mask + classical candidate fills + distance + RGB ->
per-pixel weights over the candidates, a bounded residual, and a Laplace scale (the expected
absolute error).

The filled value is a convex mixture of classical fills (``CANDIDATES``) plus a residual bounded
to ``residual_fraction`` of the candidates' spread at that pixel: out of its training
distribution the network can only choose among (and slightly between) classical answers, never
paint an arbitrary value. With ``residual_fraction`` 0 it is a pure per-pixel choice. Two
kinds of hole take the default fill's value whatever the network mixes (``fixed_at_holes``):
occlusion-like holes (as wide as the disparity jump across them, the far side on their left)
the background candidate, the far side; and with the right view, the holes where it shows
another surface nearby (``depthloop.fill.stereo.nearby_surface_at_holes``: seen through a gap,
or thin) that surface.

Every frame is normalised by its own disparity unit (``frame_scale``: the median measured
disparity), so the network sees the same numbers on any dataset, resolution and camera. The
fill is at the frame's native resolution: the network (fully convolutional) sees frames up to
``NETWORK_MAX_WIDTH`` as they are and wider ones subsampled, and its output mixes the
candidates at full resolution. Measured pixels are copied back bit-exact, as in every fill.
Its input encoding and output head live in ``depthloop.learned.encoding``, shared with
its dataset.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import torch

from depthloop.fill.candidates import CANDIDATES, candidate_fills
from depthloop.fill.confidence import confidence_from_scale
from depthloop.fill.stereo import nearby_surface_at_holes, remeasure_band
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.learned.encoding import frame_scale, guided_channels, mixture_prediction
from depthloop.network.checkpoint import LoadedModel
from depthloop.stereo.holes import left_band, occlusion_at_holes

# frames wider than this are seen by the network subsampled to at most this width: a 2048 px
# Cityscapes frame at 1/3 (683 px, near the 480 px the filler is trained at). On the test
# frames upscaled to 2048x1024 the hole error was no worse at 1/2 .. 1/4 than at full size
# (docs/history.md); every frame the pipeline scores runs at full size.
NETWORK_MAX_WIDTH = 768
# an occlusion-like hole (``depthloop.stereo.holes.occlusion_like_runs``: as wide as the disparity
# jump across it, the far side on its left) is background the right camera cannot see: it takes
# the background candidate, the far side. The street renders have few such holes, and the
# filler trained on them mixed others there, worse than the far side on every set
# (docs/history.md)
FAR_SIDE_CANDIDATE = CANDIDATES.index("background")


def at_holes(values: np.ndarray, holes: np.ndarray) -> np.ndarray:
    """(C, N) values of a (C, H, W) array at the N pixels of flat indices ``holes`` (an index
    take: several times faster than a boolean mask per channel)."""
    return values.reshape(len(values), -1).take(holes, axis=1)


def mixture_at_holes(
    codes: np.ndarray,
    holes: np.ndarray,
    candidates: np.ndarray,
    raw: np.ndarray,
    scale: float,
    residual_fraction: float,
    fixed: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's (filled codes, confidence) from the candidate fills in px and the network's
    raw output at its hole pixels (flat indices ``holes``): (len(CANDIDATES), N) and
    (GUIDED_OUTPUTS, N). The holes whose ``fixed`` value (float32 (N,) px, ``fixed_at_holes``)
    is not NaN take it, whatever the network mixes there. Measured pixels keep their code
    bit-exact and confidence 1."""
    unit = np.float32(scale)
    predicted, log_scale = mixture_prediction(
        torch.from_numpy(raw)[None], torch.from_numpy(candidates / unit)[None], residual_fraction
    )
    value = predicted[0, 0].numpy() * unit
    value = np.where(np.isnan(fixed), value, fixed)
    filled = codes.copy()
    filled.ravel()[holes] = encode_disparity(np.maximum(value, 0))
    confidence = np.ones(codes.shape, np.float32)
    confidence.ravel()[holes] = confidence_from_scale(np.exp(log_scale[0, 0].numpy()) * unit)
    return filled, confidence


def guided_result(
    codes: np.ndarray,
    candidates: np.ndarray,
    raw: np.ndarray,
    scale: float,
    residual_fraction: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's (filled codes, confidence) from its candidate fills (len(CANDIDATES), H, W)
    in px and the network's raw output (GUIDED_OUTPUTS, H, W), whichever runtime produced it.

    The mixture is evaluated at the hole pixels only (``mixture_at_holes``), the
    occlusion-like ones at their far side (``fixed_at_holes`` without a right view); measured
    pixels keep their code bit-exact and confidence 1.
    """
    holes = hole_pixels(codes)
    hole_candidates = at_holes(candidates, holes)
    disparity, valid = decode_disparity(codes)
    fixed = fixed_at_holes(disparity, valid, holes, hole_candidates)
    return mixture_at_holes(
        codes, holes, hole_candidates, at_holes(raw, holes), scale, residual_fraction, fixed
    )


def fixed_at_holes(
    disparity: np.ndarray,
    valid: np.ndarray,
    holes: np.ndarray,
    candidates: np.ndarray,
    left: np.ndarray | None = None,
    right: np.ndarray | None = None,
) -> np.ndarray:
    """The value each of the ``holes`` (flat indices, raster order) takes whatever the network
    mixes, float32 (N,) px, NaN where the network decides; ``candidates`` the candidate fills
    there ((len(CANDIDATES), N)). Occlusion-like holes (``occlusion_at_holes``) take the
    background candidate, the far side; with both views, the holes where the right view shows
    another surface nearby take it (``nearby_surface_at_holes``, against the background
    candidate). Both are the default fill's own values there."""
    background = candidates[FAR_SIDE_CANDIDATE]
    fixed = np.where(occlusion_at_holes(disparity, valid), background, np.float32(np.nan))
    if left is not None and right is not None:
        through = nearby_surface_at_holes(disparity, valid, holes, background, left, right)
        fixed = np.where(np.isnan(through), fixed, through)
    return fixed.astype(np.float32)


def took_nearby_surface(fixed: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Which of the holes ``fixed_at_holes`` fixed hold another surface nearby, bool (N,):
    those whose value is not the background candidate (the far side of an occlusion-like hole
    is; another surface is more than ``depthloop.fill.stereo.SURFACE_MIN_STEP_PX`` from it)."""
    return ~np.isnan(fixed) & (fixed != candidates[FAR_SIDE_CANDIDATE])


def hole_pixels(codes: np.ndarray) -> np.ndarray:
    """Flat indices of a map's holes (code 0), in raster order."""
    return np.flatnonzero(codes == 0)


def network_stride(width: int, max_width: int | None) -> int:
    """The subsampling that brings a frame ``width`` px wide to at most ``max_width`` for the
    network (1: native; None: no limit)."""
    return 1 if max_width is None else max(1, -(-width // max_width))


def upsampled(raw: np.ndarray, height: int, width: int) -> np.ndarray:
    """The network's coarse raw output (C, h, w) bilinearly resized to (C, height, width)
    (pixel centres aligned, as ``network_input`` samples them)."""
    if raw.shape[1:] == (height, width):
        return raw
    return np.stack(
        [cv2.resize(channel, (width, height), interpolation=cv2.INTER_LINEAR) for channel in raw]
    )


def upsampled_at_holes(raw: np.ndarray, holes: np.ndarray, height: int, width: int) -> np.ndarray:
    """``at_holes(upsampled(raw, height, width), holes)``, one channel resized at a time: a
    frame holds one full-size channel at a time instead of all of them."""
    if raw.shape[1:] == (height, width):
        return at_holes(raw, holes)
    return np.stack(
        [
            cv2.resize(channel, (width, height), interpolation=cv2.INTER_LINEAR).take(holes)
            for channel in raw
        ]
    )


def network_input(
    disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray, stride: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """(network input, candidate fills in px at full resolution, disparity unit) of a frame.

    With ``stride`` > 1 the network sees every ``stride``-th pixel (the one at the centre of
    each block), with the distance in those coarse pixels; the candidates stay at full size.
    """
    scale = frame_scale(disparity, valid)
    candidates, distance = candidate_fills(disparity, valid)
    band = left_band(valid)
    start = (stride - 1) // 2
    rows = cols = slice(start, None, stride)
    x = guided_channels(
        disparity[rows, cols],
        valid[rows, cols],
        rgb[rows, cols],
        candidates[:, rows, cols],
        distance[rows, cols] / np.float32(stride),
        band[rows, cols],
        scale,
    )
    return x, candidates, float(np.float32(scale))


def guided_prepare(
    codes: np.ndarray,
    rgb: np.ndarray,
    right: np.ndarray | None = None,
    max_width: int | None = NETWORK_MAX_WIDTH,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """Everything of a frame's guided fill before the network: (codes, network input,
    candidate fills at the holes (len(CANDIDATES), N) in the raster order of ``hole_pixels``,
    disparity unit, the holes' fixed values (``fixed_at_holes``)); ``network_input`` at the
    frame's stride. A prepared frame waiting for the network holds the candidates at its
    holes only.

    With the ``right`` view, the left-border band is matched again first
    (``depthloop.fill.stereo.remeasure_band``) and the re-measured pixels count as measured
    from then on: the network and the candidates see them so, and they keep SGBM's disparity
    and confidence 1 (on every test set their error is about that of the measured pixels)."""
    disparity, valid = decode_disparity(codes)
    if right is not None:
        disparity, valid = remeasure_band(disparity, valid, rgb, right)
        codes = encode_disparity(disparity, valid)  # measured codes survive the round trip
    stride = network_stride(codes.shape[1], max_width)
    x, candidates, scale = network_input(disparity, valid, rgb, stride)
    holes = hole_pixels(codes)
    hole_candidates = at_holes(candidates, holes)
    fixed = fixed_at_holes(disparity, valid, holes, hole_candidates, rgb, right)
    return codes, x, hole_candidates, scale, fixed


def guided_finish(
    loaded: LoadedModel,
    network: Callable[[np.ndarray], np.ndarray],
    codes: np.ndarray,
    x: np.ndarray,
    candidates: np.ndarray,
    scale: float,
    fixed: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The network on ``guided_prepare``'s input, its output resized to the frame at the holes,
    and the mixture: (filled uint16 codes, float32 confidence)."""
    holes = hole_pixels(codes)
    raw = upsampled_at_holes(network(x), holes, *codes.shape)
    fraction = residual_fraction_of(loaded)
    return mixture_at_holes(codes, holes, candidates, raw, scale, fraction, fixed)


def guided_fill(
    loaded: LoadedModel,
    codes: np.ndarray,
    rgb: np.ndarray,
    network: Callable[[np.ndarray], np.ndarray],
    max_width: int | None = NETWORK_MAX_WIDTH,
    right: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fill one frame at its own resolution: (filled uint16 codes, float32 confidence).
    With the ``right`` view its left-border band is matched again first (``guided_prepare``).

    ``network(x)`` is the raw output of ``loaded``'s network for one input (a
    ``NetworkRunner``). A frame wider than ``max_width`` is seen by the network subsampled
    (``network_input``); its output is resized back and mixes the candidate fills at full
    resolution, so every hole pixel gets a value from its own neighbourhood.
    """
    return guided_finish(loaded, network, *guided_prepare(codes, rgb, right, max_width))


def residual_fraction_of(loaded: LoadedModel) -> float:
    """The residual bound a guided checkpoint was trained with."""
    return float(loaded.extra["residual_fraction"])
