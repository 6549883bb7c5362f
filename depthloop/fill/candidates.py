"""The classical candidate fills of a map's holes, computed together in one pass.

Each hole pixel gets the nearest measurement (2-D), the farther of its row neighbours
(occlusions), the farther of its column neighbours, and the linear interpolation between its
row neighbours (slanted and textureless surfaces). The classical fills' confidence bins a pixel
by how far these disagree (``depthloop.fill.confidence``); the learned guided filler mixes them
(``depthloop.learned``).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from depthloop.fill.classical import runs_background, runs_interpolation
from depthloop.stereo.holes import hole_runs

# the classical fills the network mixes, in channel order: the nearest measurement (2-D), the
# farther of the row neighbours (occlusions), the farther of the column neighbours, and the
# linear interpolation between the row neighbours (slanted and textureless surfaces)
CANDIDATES = ("nearest", "background", "background_columns", "row_interpolation")


def nearest_measurement(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's nearest measured disparity and its distance (px) to it.

    OpenCV's labelled distance transform (5x5 Euclidean metric) is many times faster than
    SciPy's exact one on a Cityscapes frame. It takes another measurement than
    ``fill_nearest`` only at near-ties, a small share of the hole pixels whose candidates lie a
    fraction of a pixel apart; its distance is within 1 px of the exact one.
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
    given. ``np.compress`` is faster than a boolean index on scattered measurements, and
    slower on a street frame's long runs, where either is cheap beside the fills."""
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
    holes along the rows (``depthloop.fill.classical.hole_runs``; the columns as rows of the
    transposed frame): each run's two neighbours give both row fills, as
    ``background_from_sides`` and ``interpolation_from_sides`` compute them from
    ``line_sides``, without a scan of every pixel. The nearest measurement
    (``nearest_measurement``) fills lines without one.
    """
    # the nearest measurement in a second thread (OpenCV's transform releases the GIL) while
    # this one scans the runs: a quarter of the candidates' time, hidden behind the scan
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
