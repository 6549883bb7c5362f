"""The band ``remeasure_band`` matches again, from each row's first measurement, is
``left_band``'s; the measured range is the map's own."""

import numpy as np
import pytest

from depthloop.fill.stereo import first_measured, measured_range, search_range
from depthloop.stereo.holes import left_band


@pytest.mark.parametrize("seed", range(20))
def test_rows_first_measurements_give_the_left_band(seed):
    rng = np.random.default_rng(seed)
    height, width = rng.integers(1, 30, 2)
    valid = rng.random((height, width)) > rng.choice([0.1, 0.5, 0.95])
    valid[rng.integers(height)] = False  # a row without a measurement: all band
    first, has_first = first_measured(valid)
    band_width = np.where(has_first, first, width)
    band = np.arange(width)[None, :] < band_width[:, None]
    np.testing.assert_array_equal(band, left_band(valid))


def test_measured_range_ignores_holes():
    disparity = np.array([[9.0, 1.5, 30.0], [2.5, 0.0, 4.0]], np.float32)
    valid = np.array([[False, True, False], [True, False, True]])
    low, high = measured_range(disparity, valid)
    assert (low, high) == (1.5, 4.0) and low.dtype == np.float32
    assert search_range(disparity, valid) == 16
