"""Classical hole-filling baselines for disparity maps: nearest, OpenCV inpainting, IP-Basic,
an occlusion-aware background fill and an RGB-guided weighted median.

Every ``fill_*`` function takes ``disparity`` (float32, pixels) and ``valid`` (bool, same shape),
the RGB-guided ones also the left image ``rgb`` (uint8, H x W x 3), and returns a new float32
array in which measured pixels keep their input value bit-exactly and every hole holds a finite
disparity >= 0. A frame without any valid pixel has nothing to fill from: the functions raise
``ValueError`` rather than invent a value (a 0 written back in the Cityscapes encoding would
read as a valid, infinitely far measurement).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import cv2
import numpy as np
from scipy import ndimage

from depthloop.stereo.holes import hole_runs

DisparityFill = Callable[[np.ndarray, np.ndarray], np.ndarray]
GuidedDisparityFill = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]

# OpenCV inpainting: neighbourhood radius in pixels (OpenCV's documented example value; on the
# test ramp radius 2..5 changes the hole error by < 0.02 px).
INPAINT_RADIUS_PX = 3
# Telea inpainting of float32 input loses precision at unit scale (mean hole error 0.92 px on
# the test ramp, 0.11 px once scaled); 256 is Cityscapes' own 1/256 px step. NS is unaffected.
INPAINT_SCALE = 256.0

# IP-Basic kernels (Ku et al. 2018), named by shape and size.
FULL_KERNEL_5 = np.ones((5, 5), np.uint8)
FULL_KERNEL_7 = np.ones((7, 7), np.uint8)
FULL_KERNEL_31 = np.ones((31, 31), np.uint8)
DIAMOND_KERNEL_5 = np.array(
    [
        [0, 0, 1, 0, 0],
        [0, 1, 1, 1, 0],
        [1, 1, 1, 1, 1],
        [0, 1, 1, 1, 0],
        [0, 0, 1, 0, 0],
    ],
    np.uint8,
)
# Median blur size; cv2.medianBlur accepts only 3 or 5 for float32 images.
MEDIAN_KERNEL_SIZE = 5
# Bilateral blur as in IP-Basic; the colour sigma is in disparity pixels instead of metres.
BILATERAL_DIAMETER = 5
BILATERAL_SIGMA_COLOR = 1.5
BILATERAL_SIGMA_SPACE = 2.0
# Weighted median over a nearest fill, guided by the left RGB image (Zhang et al. 2014, OpenCV
# ximgproc): radius 7 gave the lowest hole error of the radii tried on the embedded test split
# (docs/history.md). The colour sigma is OpenCV's default, 25.5, the
# one every run has used: a 25.0 once written here went to the call in dst's place, ignored.
WEIGHTED_MEDIAN_RADIUS_PX = 7
WEIGHTED_MEDIAN_SIGMA = 25.5
# the weighted median's seed of OpenCV's random generator: 0 stands for its default state, the
# one a fresh thread starts with
WEIGHTED_MEDIAN_SEED = 0
_WEIGHTED_MEDIAN_TURN = threading.Lock()  # one weighted median filter at a time per process
# IP-Basic marks empty pixels with 0 in its working image; every filled value is shifted to
# at least this, so a measured disparity of exactly 0 (Cityscapes p = 1) is not taken for a hole.
FILLED_OFFSET = 1.0


def _check_inputs(disparity: np.ndarray, valid: np.ndarray) -> None:
    """Raise ValueError unless the inputs are a float32 map, a bool mask, and fillable."""
    if disparity.dtype != np.float32 or disparity.ndim != 2:
        raise ValueError(
            f"disparity must be a 2-D float32 array, got {disparity.ndim}-D {disparity.dtype}; "
            "decode the PNG with (p - 1) / 256 as float32 first"
        )
    if valid.dtype != np.bool_ or valid.shape != disparity.shape:
        raise ValueError(
            f"valid must be a bool array of shape {disparity.shape}, "
            f"got {valid.dtype} of shape {valid.shape}"
        )
    if not valid.any():
        raise ValueError("no valid pixel to fill from: every pixel of the frame is a hole")
    measured = disparity[valid]
    if not np.isfinite(measured).all() or (measured < 0).any():
        raise ValueError("valid disparities must be finite and >= 0; fix the mask or the decoding")


def _nearest_filled(image: np.ndarray, filled: np.ndarray) -> np.ndarray:
    """Copy into every unfilled pixel the value of its nearest filled pixel (Euclidean)."""
    # distance transform of the holes, keeping for each pixel the index of its nearest filled one
    rows, cols = ndimage.distance_transform_edt(
        ~filled, return_distances=False, return_indices=True
    )
    return image[rows, cols]


def fill_nearest(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill each hole with the disparity of its nearest valid pixel (Euclidean distance)."""
    _check_inputs(disparity, valid)
    return _nearest_filled(disparity, valid)


def _fill_inpaint(disparity: np.ndarray, valid: np.ndarray, flag: int, radius: int) -> np.ndarray:
    """Fill holes with cv2.inpaint (``flag``) on the disparity scaled by INPAINT_SCALE."""
    _check_inputs(disparity, valid)
    # scale up so Telea's float path keeps sub-pixel precision; holes start at 0, not stale values
    source = np.where(valid, disparity * np.float32(INPAINT_SCALE), np.float32(0))
    holes = (~valid).astype(np.uint8)
    # inpaint the holes from their surroundings, back to disparity pixels
    inpainted = cv2.inpaint(source, holes, radius, flag) / np.float32(INPAINT_SCALE)
    # Telea extrapolates gradients and can dip below 0 next to zero disparity; disparity is >= 0
    inpainted = np.maximum(inpainted, np.float32(0))
    # measured pixels exactly as measured
    return np.where(valid, disparity, inpainted).astype(np.float32)


def fill_inpaint_telea(
    disparity: np.ndarray, valid: np.ndarray, radius: int = INPAINT_RADIUS_PX
) -> np.ndarray:
    """Fill holes by OpenCV's fast-marching inpainting (Telea 2004)."""
    return _fill_inpaint(disparity, valid, cv2.INPAINT_TELEA, radius)


def fill_inpaint_ns(
    disparity: np.ndarray, valid: np.ndarray, radius: int = INPAINT_RADIUS_PX
) -> np.ndarray:
    """Fill holes by OpenCV's Navier-Stokes inpainting (Bertalmio et al. 2001)."""
    return _fill_inpaint(disparity, valid, cv2.INPAINT_NS, radius)


def ip_basic_steps(
    disparity: np.ndarray, valid: np.ndarray, prefer_background: bool = True
) -> dict[str, np.ndarray]:
    """Run IP-Basic's fast depth completion on a disparity map and return every step.

    IP-Basic dilates (max filter) an inverted depth map so that nearer surfaces win. Disparity is
    already larger for nearer surfaces, so without inversion dilation prefers the foreground, as
    IP-Basic does for LiDAR (``prefer_background=False``). Stereo holes are mostly occlusions,
    which belong to the background side of an edge, so by default the disparity is inverted and
    the farther surface wins (on a 20 px occlusion strip: 3.5 px mean error against 11.2 px
    without inversion; strips under ~8 px are bridged by the close, whose erosion then favours
    the foreground). Each topmost filled value is extended up to the image top (sky and
    the upper parts of facades are where stereo matching fails; a facade has constant disparity
    up a column, sky's true disparity is near 0 and is overestimated). Holes still empty after
    the 31x31 fill take their nearest filled value, so every hole is filled.

    Returns float32 images in disparity pixels, NaN where a step has not filled a pixel yet,
    keyed in pipeline order; ``"filled"`` is the final result, measured pixels restored.
    """
    _check_inputs(disparity, valid)
    far = np.float32(disparity[valid].min())
    near = np.float32(disparity[valid].max())
    # working image: > 0 where filled, 0 where empty; inverted when the background should win
    measured = (near - disparity) if prefer_background else (disparity - far)
    work = np.where(valid, measured + np.float32(FILLED_OFFSET), np.float32(0))

    def to_disparity(image: np.ndarray) -> np.ndarray:
        """Undo offset and inversion; NaN where the working image is still empty."""
        shifted = image - np.float32(FILLED_OFFSET)
        values = (near - shifted) if prefer_background else (shifted + far)
        return np.where(image > 0, values, np.float32(np.nan)).astype(np.float32)

    steps: dict[str, np.ndarray] = {}
    # dilate with a diamond: the larger working value (background by default) spreads 2 px
    work = cv2.dilate(work, DIAMOND_KERNEL_5)
    steps["dilated"] = to_disparity(work)
    # close small gaps between filled regions
    work = cv2.morphologyEx(work, cv2.MORPH_CLOSE, FULL_KERNEL_5)
    steps["closed"] = to_disparity(work)
    # fill small holes from a 7x7 dilation, only where still empty
    work = np.where(work > 0, work, cv2.dilate(work, FULL_KERNEL_7))
    steps["small_filled"] = to_disparity(work)
    # extend each column's topmost filled value up to the top row
    filled = work > 0
    top_row = np.argmax(filled, axis=0)
    top_value = work[top_row, np.arange(work.shape[1])]
    above_top = np.arange(work.shape[0])[:, None] < top_row[None, :]
    work = np.where(above_top, top_value[None, :], work)
    steps["extended"] = to_disparity(work)
    # fill large holes from a 31x31 dilation, only where still empty
    work = np.where(work > 0, work, cv2.dilate(work, FULL_KERNEL_31))
    steps["large_filled"] = to_disparity(work)
    # fill whatever is left (holes wider than 31 px) with the nearest filled value
    work = _nearest_filled(work, work > 0)
    steps["remaining_filled"] = to_disparity(work)
    # median blur removes the blocky edges the dilations left
    work = cv2.medianBlur(work, MEDIAN_KERNEL_SIZE)
    steps["median"] = to_disparity(work)
    # edge-preserving bilateral blur smooths the surfaces
    work = cv2.bilateralFilter(
        work, BILATERAL_DIAMETER, BILATERAL_SIGMA_COLOR, BILATERAL_SIGMA_SPACE
    )
    steps["bilateral"] = to_disparity(work)
    # back to disparity, clipped at 0, with measured pixels exactly as measured
    completed = np.maximum(steps["bilateral"], np.float32(0))
    steps["filled"] = np.where(valid, disparity, completed).astype(np.float32)
    return steps


def fill_ip_basic(
    disparity: np.ndarray, valid: np.ndarray, prefer_background: bool = True
) -> np.ndarray:
    """Fill holes by IP-Basic morphological completion; see ``ip_basic_steps``."""
    return ip_basic_steps(disparity, valid, prefer_background)["filled"]


def _row_neighbour(valid: np.ndarray, before: bool) -> np.ndarray:
    """Column (int32) of the nearest valid pixel before (or after) each pixel on its row; -1
    where there is none."""
    width = valid.shape[1]
    index = np.arange(width, dtype=np.int32)[None, :]
    if before:
        # running maximum of the valid columns seen so far
        return np.maximum.accumulate(np.where(valid, index, np.int32(-1)), axis=1)
    # the same from the other end: running minimum over the reversed row
    reversed_ = np.where(valid, index, np.int32(width))[:, ::-1]
    nearest = np.minimum.accumulate(reversed_, axis=1)[:, ::-1]
    return np.where(nearest == width, np.int32(-1), nearest)


def line_sides(
    disparity: np.ndarray, valid: np.ndarray, axis: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(index before, value before, index after, value after) of each pixel's nearest valid
    neighbours on its line (a row for ``axis`` 1, a column for ``axis`` 0); the index is -1
    and the value NaN where a side has none."""
    if axis == 0:
        # columns as contiguous rows: the running scans are several times faster along rows
        sides = line_sides(np.ascontiguousarray(disparity.T), np.ascontiguousarray(valid.T), 1)
        index_before, value_before, index_after, value_after = (
            np.ascontiguousarray(side.T) for side in sides
        )
        return index_before, value_before, index_after, value_after
    rows = (np.arange(valid.shape[0], dtype=np.int64) * valid.shape[1])[:, None]
    flat = disparity.ravel()

    def side(before: bool) -> tuple[np.ndarray, np.ndarray]:
        """(index, value) of the nearest valid pixel before (or after) each pixel on its row."""
        index = _row_neighbour(valid, before)
        value = flat.take(rows + np.maximum(index, 0))
        return index, np.where(index >= 0, value, np.float32(np.nan))

    return (*side(True), *side(False))


def _nearest_in_empty_lines(
    image: np.ndarray, filled: np.ndarray, lines: np.ndarray, axis: int
) -> np.ndarray:
    """``_nearest_filled(image, filled)`` in the lines ``lines`` (indices, ascending; rows for
    ``axis`` 1, columns for ``axis`` 0) that have no filled pixel, from the exact transform of
    the lines within reach of them only: rows ``(len(lines), W)``, columns ``(H, len(lines))``.

    The transform runs on a crop of lines around them, first twice as many either side as
    there are empty lines. A pixel's nearest filled pixel in the crop is its nearest in the
    frame where it is nearer than every line outside the crop; otherwise its distance bounds
    the true one, and the crop widened by the largest such distance holds every candidate.
    Lines outside then hold no pixel as near, so the transform, run in the map's own
    orientation, breaks its ties as on the whole frame (tests/unit/fill/test_classical.py
    checks it against the whole frame on random masks with ties). On a 2048x1024 street frame
    whose bottom 85 rows are empty it transforms about 250 rows instead of 1024.
    """
    length = filled.shape[0] if axis == 1 else filled.shape[1]
    reach = 2 * len(lines)
    while True:
        crop = slice(max(0, int(lines[0]) - reach), min(length, int(lines[-1]) + reach + 1))
        window = (crop,) if axis == 1 else (slice(None), crop)
        along = lines - crop.start  # the empty lines' places in the crop
        picked = (along,) if axis == 1 else (slice(None), along)
        rows, cols = (
            index[picked]
            for index in ndimage.distance_transform_edt(
                ~filled[window], return_distances=False, return_indices=True
            )
        )
        # each picked pixel's place in the crop, and the nearest line outside it either side
        if axis == 1:
            along = along[:, None]
            distance = np.hypot(rows - along, cols - np.arange(rows.shape[1])[None, :])
        else:
            along = along[None, :]
            distance = np.hypot(rows - np.arange(rows.shape[0])[:, None], cols - along)
        before = along + 1 if crop.start > 0 else np.inf
        after = crop.stop - crop.start - along if crop.stop < length else np.inf
        # a crop without a filled pixel has index -1 everywhere: never taken
        if (rows >= 0).all() and (distance < np.minimum(before, after)).all():
            return image[window][rows, cols]
        reach = int(np.ceil(distance.max())) + 1 if (rows >= 0).all() else 2 * reach


def _fill_empty_lines(
    filled: np.ndarray,
    disparity: np.ndarray,
    valid: np.ndarray,
    axis: int,
    nearest: np.ndarray | None = None,
) -> np.ndarray:
    """Lines (along ``axis``) with no measurement at all take the nearest valid pixel in 2-D
    (``nearest``: the frame's nearest fill, when the caller has it already; otherwise the exact
    transform of the lines near them: ``_nearest_in_empty_lines``)."""
    empty = ~valid.any(axis=axis, keepdims=True)
    if not empty.any():
        return filled
    if nearest is not None:
        return np.where(empty, nearest, filled)
    lines = np.flatnonzero(empty)
    result = filled.copy()
    result[(lines,) if axis == 1 else (slice(None), lines)] = _nearest_in_empty_lines(
        disparity, valid, lines, axis
    )
    return result


def background_from_sides(
    sides: tuple[np.ndarray, ...],
    disparity: np.ndarray,
    valid: np.ndarray,
    axis: int,
    nearest: np.ndarray | None = None,
) -> np.ndarray:
    """``fill_background`` from the line sides ``line_sides(disparity, valid, axis)``."""
    _, before, _, after = sides
    # fmin ignores a missing (NaN) side; both missing only on empty lines, filled below
    background = np.fmin(before, after)
    background = _fill_empty_lines(background, disparity, valid, axis, nearest)
    return np.where(valid, disparity, background).astype(np.float32)


def runs_background(length: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """The background fill of each hole of the runs ``hole_runs`` gives, in their raster order:
    the smaller of the measurements either side of its run (one side only: that one; none:
    NaN), as ``background_from_sides`` computes it (fmin ignores a missing, NaN, side)."""
    return np.repeat(np.fmin(before, after), length)


def runs_interpolation(length: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """The row interpolation of each hole of the runs ``hole_runs`` gives, in their raster
    order, as ``interpolation_from_sides`` computes it: a hole k + 1 px into a gap of
    length + 1 px between its run's neighbours is before + (after - before) * (k + 1) /
    (length + 1), in float64; one side missing: the other's value; none: NaN."""
    one_sided = np.isnan(before) | np.isnan(after)
    base = np.where(np.isnan(before), after, before)
    slope = np.where(one_sided, np.float32(0), after - before)
    first_hole = np.cumsum(length) - length  # each run's first hole among the holes
    position = np.arange(1, int(length.sum()) + 1) - np.repeat(first_hole, length)  # k + 1
    weight = position / np.repeat(length + 1, length)
    return np.repeat(base, length) + np.repeat(slope, length) * weight


def _row_fill(
    disparity: np.ndarray,
    valid: np.ndarray,
    fill: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
) -> np.ndarray:
    """The map with its holes set to ``fill`` (``runs_background`` or ``runs_interpolation``)
    of its row runs, one run of holes at a time (a row with none: NaN, left to
    ``_fill_empty_lines``). The same values as the side scans of ``line_sides``, from the
    runs' two ends instead of a running scan over every pixel, which is several times
    faster."""
    length, before, after, _ = hole_runs(disparity, valid)
    filled = disparity.copy()
    if length.size:
        filled[~valid] = fill(length, before, after)
    return filled


def fill_background(disparity: np.ndarray, valid: np.ndarray, axis: int = 1) -> np.ndarray:
    """Fill each hole with the smaller of the nearest valid disparities on either side of it on
    its row (``axis`` 1; its column for ``axis`` 0): the farther surface, the usual
    post-processing of left-view stereo occlusions.

    A hole with a valid pixel on one side only takes that one; a line without any valid pixel
    falls back to the nearest valid pixel in 2-D. The same values as ``background_from_sides``
    of ``line_sides``, from the hole runs' ends (``_row_fill``).
    """
    _check_inputs(disparity, valid)
    if axis == 0:  # columns as contiguous rows
        across = np.ascontiguousarray(disparity.T), np.ascontiguousarray(valid.T)
        background = np.ascontiguousarray(_row_fill(*across, runs_background).T)
    else:
        background = _row_fill(disparity, valid, runs_background)
    # in the map's own orientation: the 2-D nearest fill breaks its ties by it
    return _fill_empty_lines(background, disparity, valid, axis)


def interpolation_from_sides(
    sides: tuple[np.ndarray, ...],
    disparity: np.ndarray,
    valid: np.ndarray,
    nearest: np.ndarray | None = None,
) -> np.ndarray:
    """``fill_row_interpolation`` from the row sides ``line_sides(disparity, valid, 1)``."""
    left_col, left, right_col, right = sides
    columns = np.arange(disparity.shape[1], dtype=np.float32)[None, :]
    weight = (columns - left_col) / np.maximum(right_col - left_col, 1).astype(np.float32)
    between = left + (right - left) * weight
    interpolated = np.where(np.isnan(left), right, np.where(np.isnan(right), left, between))
    interpolated = _fill_empty_lines(interpolated, disparity, valid, 1, nearest)
    return np.where(valid, disparity, interpolated).astype(np.float32)


def fill_row_interpolation(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill each hole by linear interpolation between its nearest valid row neighbours (one
    side only: that one's value): right for slanted and textureless surfaces, wrong across
    an occlusion."""
    _check_inputs(disparity, valid)
    # the values of ``interpolation_from_sides(line_sides(...))``, from the hole runs' ends
    interpolated = _row_fill(disparity, valid, runs_interpolation)
    return _fill_empty_lines(interpolated, disparity, valid, 1)


def fill_weighted_median(disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Nearest fill, then a weighted median guided by the RGB image: hole values follow the
    colour edges of the image instead of the nearest measurement's Voronoi cells.

    OpenCV's filter draws from the calling thread's OpenCV random generator, which this seeds
    (``cv2.setRNGSeed(WEIGHTED_MEDIAN_SEED)``) so that a frame's fill does not depend on what
    the thread filled before; and it corrupts memory when two threads run it at once, so calls
    in one process take turns (a Dask worker with several threads, a thread pool of the API).
    """
    _check_inputs(disparity, valid)
    if rgb.dtype != np.uint8 or rgb.shape != (*disparity.shape, 3):
        raise ValueError(f"rgb must be uint8 of shape {(*disparity.shape, 3)}, got {rgb.shape}")
    nearest = _nearest_filled(disparity, valid)
    with _WEIGHTED_MEDIAN_TURN:
        cv2.setRNGSeed(WEIGHTED_MEDIAN_SEED)
        # median weighted by colour similarity to the centre pixel, over a (2r+1)^2 window
        smoothed = cv2.ximgproc.weightedMedianFilter(
            np.ascontiguousarray(rgb),
            nearest,
            WEIGHTED_MEDIAN_RADIUS_PX,
            sigma=WEIGHTED_MEDIAN_SIGMA,
        )
    return np.where(valid, disparity, smoothed).astype(np.float32)


MAP_ALONE_FILLS: dict[str, DisparityFill] = {
    "nearest": fill_nearest,
    "inpaint_telea": fill_inpaint_telea,
    "inpaint_ns": fill_inpaint_ns,
    "ip_basic": fill_ip_basic,
    "background": fill_background,
    "background_columns": lambda disparity, valid: fill_background(disparity, valid, axis=0),
    "row_interpolation": fill_row_interpolation,
}
RGB_GUIDED_FILLS: dict[str, GuidedDisparityFill] = {"weighted_median": fill_weighted_median}
