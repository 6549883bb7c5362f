"""The classical hole-filling baselines (``depthloop.fill.classical``), table-driven over
MAP_ALONE_FILLS; ``fill_background`` from the hole runs' ends gives the bits of the side scans'
``background_from_sides(line_sides(...))``, empty lines and NaN at holes included, and the empty
lines take the whole frame's nearest pixel."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.fill.classical import (
    MAP_ALONE_FILLS,
    _fill_empty_lines,
    _nearest_filled,
    background_from_sides,
    fill_background,
    fill_ip_basic,
    fill_nearest,
    fill_row_interpolation,
    ip_basic_steps,
    line_sides,
)

METHODS = sorted(MAP_ALONE_FILLS)

# Mean absolute error on the holes of the planar ramp below, in disparity pixels: measured
# 0.116 / 0.117 / 0.072 / 0.266 (nearest, Telea, NS, IP-Basic) over three seeds, tolerances
# with ~50 % margin. Filling every hole with the mean measured value scores about 1.2, so each
# bound rules out a trivial fill.
RAMP_TOLERANCE_PX = {
    "nearest": 0.18,
    "inpaint_telea": 0.18,
    "inpaint_ns": 0.11,
    "ip_basic": 0.40,
    # background: 0.197 / 0.188 / 0.190; on a ramp the farther (lower) side is always the left one
    "background": 0.30,
    # background_columns: 0.331 / 0.326 / 0.318; the ramp rises twice as fast down a column
    "background_columns": 0.50,
    # row_interpolation: 0.003 / 0.005 / 0.003; exact on a plane up to the 1-column ends
    "row_interpolation": 0.02,
}


def bits(values: np.ndarray) -> np.ndarray:
    """View float32 values as their bit patterns, so 0.0 and -0.0 differ."""
    return values.view(np.uint32)


@pytest.fixture
def ramp() -> tuple[np.ndarray, np.ndarray]:
    """Return a 48x64 planar disparity ramp with ~40 % random holes and a block hole."""
    rows, cols = np.mgrid[0:48, 0:64].astype(np.float32)
    disparity = (10 + 0.05 * cols + 0.1 * rows).astype(np.float32)
    valid = np.random.default_rng(0).random(disparity.shape) > 0.4
    valid[10:25, 20:40] = False
    return disparity, valid


@pytest.fixture
def rough() -> tuple[np.ndarray, np.ndarray]:
    """Return a 32x32 map of random disparities in [0, 100) with measured zeros, half holes."""
    # seed 16: Telea inpainting dips below 0 here unless clipped
    rng = np.random.default_rng(16)
    disparity = (rng.random((32, 32)) * 100).astype(np.float32)
    disparity[:, :4] = 0  # measured pixels at zero disparity (Cityscapes p = 1)
    valid = rng.random(disparity.shape) > 0.5
    return disparity, valid


@pytest.fixture
def wide_hole() -> tuple[np.ndarray, np.ndarray]:
    """Return a 40x100 map measured only in its last 8 columns: a hole wider than 31 px."""
    disparity = np.tile(np.linspace(5, 20, 100, dtype=np.float32), (40, 1))
    valid = np.zeros(disparity.shape, bool)
    valid[:, -8:] = True
    return disparity, valid


@pytest.mark.parametrize("frame", ["ramp", "rough", "wide_hole"])
@pytest.mark.parametrize("method", METHODS)
def test_fills_every_hole_and_keeps_measured_pixels(method, frame, request):
    disparity, valid = request.getfixturevalue(frame)
    filled = MAP_ALONE_FILLS[method](disparity, valid)
    assert filled.dtype == np.float32 and filled.shape == disparity.shape
    assert np.isfinite(filled).all()
    assert (filled >= 0).all()
    np.testing.assert_array_equal(bits(filled[valid]), bits(disparity[valid]))


@pytest.mark.parametrize("method", METHODS)
def test_does_not_mutate_inputs(method, rough):
    disparity, valid = rough
    disparity_before, valid_before = disparity.copy(), valid.copy()
    filled = MAP_ALONE_FILLS[method](disparity, valid)
    np.testing.assert_array_equal(bits(disparity), bits(disparity_before))
    np.testing.assert_array_equal(valid, valid_before)
    assert not np.shares_memory(filled, disparity)


@pytest.mark.parametrize("method", METHODS)
def test_recovers_planar_ramp(method, ramp):
    disparity, valid = ramp
    filled = MAP_ALONE_FILLS[method](disparity, valid)
    error = np.abs(filled - disparity)[~valid].mean()
    assert error < RAMP_TOLERANCE_PX[method]


@pytest.mark.parametrize("method", METHODS)
def test_frame_without_holes_comes_back_identical(method, ramp):
    disparity, _ = ramp
    filled = MAP_ALONE_FILLS[method](disparity, np.ones(disparity.shape, bool))
    np.testing.assert_array_equal(bits(filled), bits(disparity))
    assert filled is not disparity


@pytest.mark.parametrize("method", METHODS)
def test_frame_without_valid_pixel_raises(method, ramp):
    disparity, _ = ramp
    with pytest.raises(ValueError, match="no valid pixel"):
        MAP_ALONE_FILLS[method](disparity, np.zeros(disparity.shape, bool))


@pytest.mark.parametrize("method", METHODS)
def test_measured_zero_disparity_is_not_a_hole(method):
    disparity = np.zeros((16, 16), np.float32)
    valid = np.ones(disparity.shape, bool)
    valid[4:12, 4:12] = False
    filled = MAP_ALONE_FILLS[method](disparity, valid)
    np.testing.assert_allclose(filled, 0, atol=1e-6)


@pytest.mark.parametrize(
    ("disparity", "valid", "message"),
    [
        (np.ones((4, 4), np.float64), np.ones((4, 4), bool), "float32"),
        (np.ones((4, 4), np.float32), np.ones((4, 5), bool), "shape"),
        (np.ones((4, 4), np.float32), np.ones((4, 4), np.uint8), "bool"),
        (np.full((4, 4), np.nan, np.float32), np.ones((4, 4), bool), "finite"),
        (np.full((4, 4), -1, np.float32), np.ones((4, 4), bool), ">= 0"),
    ],
)
@pytest.mark.parametrize("method", METHODS)
def test_rejects_bad_inputs(method, disparity, valid, message):
    with pytest.raises(ValueError, match=message):
        MAP_ALONE_FILLS[method](disparity, valid)


def test_nearest_fill_on_hand_built_example():
    # measured: 1.5 at (0, 0), 2.5 at (1, 2), 3.5 at (3, 1); no hole is equidistant to two
    disparity = np.zeros((5, 5), np.float32)
    valid = np.zeros((5, 5), bool)
    for (row, col), value in {(0, 0): 1.5, (1, 2): 2.5, (3, 1): 3.5}.items():
        disparity[row, col], valid[row, col] = value, True
    expected = np.array(
        [
            [1.5, 1.5, 2.5, 2.5, 2.5],
            [1.5, 2.5, 2.5, 2.5, 2.5],
            [3.5, 3.5, 2.5, 2.5, 2.5],
            [3.5, 3.5, 3.5, 3.5, 2.5],
            [3.5, 3.5, 3.5, 3.5, 3.5],
        ],
        np.float32,
    )
    np.testing.assert_array_equal(fill_nearest(disparity, valid), expected)


def test_ip_basic_steps_end_in_fill_ip_basic(ramp):
    disparity, valid = ramp
    steps = ip_basic_steps(disparity, valid)
    assert list(steps)[-1] == "filled"
    assert all(
        image.dtype == np.float32 and image.shape == disparity.shape for image in steps.values()
    )
    # early steps leave the block hole's centre empty (NaN), the last ones fill everything
    assert np.isnan(steps["dilated"][17, 30])
    assert np.isfinite(steps["large_filled"]).all()
    np.testing.assert_array_equal(bits(steps["filled"]), bits(fill_ip_basic(disparity, valid)))


def test_ip_basic_fills_occlusion_from_background():
    # a 30 px foreground over a 10 px background occludes the 20 px strip on its left
    disparity = np.full((60, 120), 10, np.float32)
    disparity[15:45, 60:80] = 30
    valid = np.ones(disparity.shape, bool)
    valid[15:45, 40:60] = False
    background_error = np.abs(fill_ip_basic(disparity, valid) - 10)[~valid].mean()
    foreground_error = np.abs(fill_ip_basic(disparity, valid, prefer_background=False) - 10)
    # measured 3.5 px vs 11.2 px
    assert background_error < 5
    assert foreground_error[~valid].mean() > 2 * background_error


# ---------------------------------------------------- the background fill from the hole runs' ends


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


def test_column_background_and_row_interpolation_tables():
    disparity = np.array([[4, 0, 0, 0, 8], [0, 0, 0, 0, 0], [2, 0, 0, 0, 6]], np.float32)
    valid = disparity > 0
    interpolated = fill_row_interpolation(disparity, valid)
    np.testing.assert_allclose(interpolated[0], [4, 5, 6, 7, 8])
    np.testing.assert_allclose(interpolated[2], [2, 3, 4, 5, 6])
    columns = fill_background(disparity, valid, axis=0)
    np.testing.assert_array_equal(columns[:, 0], [4, 2, 2])  # the farther of up and down
    np.testing.assert_array_equal(columns[:, 4], [8, 6, 6])
