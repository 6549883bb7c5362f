"""The band's widths (``band_widths``, what ``remeasure_band`` matches again) give
``left_band``, holes with no measurement left of them; the measured range is the map's own."""

import numpy as np
import pytest

from depthloop.fill.stereo import measured_range, search_range
from depthloop.stereo.holes import band_widths, left_band


@pytest.mark.parametrize("seed", range(20))
def test_band_widths_give_the_left_band(seed):
    rng = np.random.default_rng(seed)
    height, width = rng.integers(1, 30, 2)
    valid = rng.random((height, width)) > rng.choice([0.1, 0.5, 0.95])
    valid[rng.integers(height)] = False  # a row without a measurement: all band
    widths = band_widths(valid)
    # the accumulated mask: a hole until the row's first measurement
    np.testing.assert_array_equal(left_band(valid), ~np.maximum.accumulate(valid, axis=1))
    for row, width_ in enumerate(widths):
        measured = np.flatnonzero(valid[row])
        assert width_ == (measured[0] if measured.size else width)


def test_measured_range_ignores_holes():
    disparity = np.array([[9.0, 1.5, 30.0], [2.5, 0.0, 4.0]], np.float32)
    valid = np.array([[False, True, False], [True, False, True]])
    low, high = measured_range(disparity, valid)
    assert (low, high) == (1.5, 4.0) and low.dtype == np.float32
    assert search_range(disparity, valid) == 16
