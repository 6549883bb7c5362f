"""Algorithm 1 of the paper, vectorised: measured pixels stay, holes come from a prediction."""

from __future__ import annotations

import numpy as np


def fill_holes(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Algorithm 1 on uint16 codes: keep every measured pixel bit-exact, take holes from the
    prediction (a predicted 0 stays a hole)."""
    if measured.shape != predicted.shape:
        raise ValueError(f"measured {measured.shape} and predicted {predicted.shape} differ")
    return np.where(measured > 0, measured, predicted)
