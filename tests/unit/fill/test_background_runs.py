"""``fill_background`` from the hole runs' ends gives the bits of the side scans'
``background_from_sides(line_sides(...))``, empty lines and NaN at holes included."""

import numpy as np
import pytest

from depthloop.classical import background_from_sides, fill_background, line_sides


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
