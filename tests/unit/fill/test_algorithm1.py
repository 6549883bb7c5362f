"""Algorithm 1 (``depthloop.fill.algorithm1``): measured pixels stay, holes come from a
prediction."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.fill.algorithm1 import fill_holes


def test_fill_holes_keeps_measured_and_takes_holes_from_prediction():
    measured = np.array([[0, 5, 0], [7, 0, 65535]], np.uint16)
    predicted = np.array([[9, 9, 0], [9, 3, 9]], np.uint16)
    filled = fill_holes(measured, predicted)
    np.testing.assert_array_equal(filled, [[9, 5, 0], [7, 3, 65535]])
    assert filled.dtype == np.uint16
    with pytest.raises(ValueError):
        fill_holes(measured, predicted[:, :2])
