"""``fill_background`` from the hole runs' ends gives the bits of the side scans'
``background_from_sides(line_sides(...))``, empty lines and NaN at holes included."""

import numpy as np
import pytest

from depthloop.fill.classical import (
    _fill_empty_lines,
    _nearest_filled,
    background_from_sides,
    fill_background,
    line_sides,
)


def side_scans(disparity: np.ndarray, valid: np.ndarray, axis: int) -> np.ndarray:
    return background_from_sides(line_sides(disparity, valid, axis), disparity, valid, axis)


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("seed", range(40))
def test_runs_give_the_side_scans_bits(seed, axis):
    rng = np.random.default_rng(seed)
    height, width = rng.integers(1, 40, 2)
    disparity = rng.uniform(0, 50, (height, width)).astype(np.float32)
    valid = rng.random((height, width)) > rng.choice([0.02, 0.3, 0.5, 0.9, 0.99])
    valid.flat[rng.integers(valid.size)] = True  # at least one measurement
    if seed % 3 == 0:
        valid[rng.integers(height)] = False  # an empty row ...
        valid[:, rng.integers(width)] = False  # ... and column: the 2-D nearest fill
        valid.flat[rng.integers(valid.size)] = True
    if seed % 5 == 0:
        disparity[~valid] = np.nan  # hole values are never read
    if not valid.any():
        return
    filled = fill_background(disparity, valid, axis)
    expected = side_scans(disparity, valid, axis)
    assert filled.dtype == np.float32 and filled.flags.c_contiguous
    assert np.array_equal(filled.view(np.uint32), expected.view(np.uint32))


def test_hand_built_rows():
    disparity = np.array([[0, 5, 0, 0, 3, 0], [0, 0, 0, 0, 0, 0], [9, 0, 2, 0, 0, 7]], np.float32)
    valid = disparity > 0
    filled = fill_background(disparity, valid)
    np.testing.assert_array_equal(filled[0], [5, 5, 3, 3, 3, 3])
    np.testing.assert_array_equal(filled[2], [9, 2, 2, 2, 2, 7])
    assert np.isfinite(filled[1]).all()  # the empty row: its nearest measurements in 2-D


def whole_frame_nearest(filled, disparity, valid, axis):
    """The empty lines' fill from the whole frame's exact nearest fill (the transform's ties)."""
    empty = ~valid.any(axis=axis, keepdims=True)
    return np.where(empty, _nearest_filled(disparity, valid), filled)


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("seed", range(60))
def test_empty_lines_take_the_whole_frames_nearest_pixel(seed, axis):
    rng = np.random.default_rng(seed)
    height, width = rng.integers(2, 48, 2)
    valid = rng.random((height, width)) < rng.choice([0.01, 0.05, 0.3, 0.7])
    for _ in range(rng.integers(1, 4)):  # blocks of empty rows and columns
        start, size = rng.integers(height), rng.integers(1, 12)
        valid[start : start + size] = False
        start, size = rng.integers(width), rng.integers(1, 12)
        valid[:, start : start + size] = False
    valid.flat[rng.integers(valid.size)] = True
    # whole-pixel disparities on a pixel grid: many pixels at the same distance (ties)
    disparity = rng.integers(0, 30, (height, width)).astype(np.float32)
    background = rng.uniform(0, 1, (height, width)).astype(np.float32)
    expected = whole_frame_nearest(background, disparity, valid, axis)
    got = _fill_empty_lines(background, disparity, valid, axis)
    assert np.array_equal(got, expected)


@pytest.mark.parametrize("axis", [0, 1])
def test_a_crop_too_short_for_a_pixel_is_widened(axis):
    # row 10 is the only empty one: its first crop (rows 8-12) has measurements at column 0
    # only, while its far end is 3 px from the one of row 7, outside that crop
    valid = np.zeros((20, 40), bool)
    valid[:, 0] = True
    valid[7] = [False] * 39 + [True]
    valid[10] = False
    disparity = np.where(valid, np.float32(5), np.float32(0))
    disparity[7, 39] = 9
    background = np.full((20, 40), -1, np.float32)
    if axis == 0:  # the same as an empty column
        disparity, valid, background = disparity.T.copy(), valid.T.copy(), background.T.copy()
    got = _fill_empty_lines(background, disparity, valid, axis)
    assert np.array_equal(got, whole_frame_nearest(background, disparity, valid, axis))
    line = got[10] if axis == 1 else got[:, 10]
    assert line[-1] == 9 and line[0] == 5
