"""Algorithm 1 of the paper, vectorised: measured pixels stay, holes come from a prediction."""

from __future__ import annotations

import numpy as np


def fill_holes(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Algorithm 1 of the paper on uint16 codes: measured pixels stay, holes take the prediction.

    Args:
        measured: uint16 (H, W) Cityscapes codes of the measured map, 0 at holes.
        predicted: uint16 (H, W) Cityscapes codes of a prediction of the same frame.

    Returns:
        uint16 (H, W) codes: every measured pixel bit-exact, each hole the prediction's code
        there (a predicted 0 stays a hole).

    Raises:
        ValueError: ``measured`` and ``predicted`` differ in shape.

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> measured = np.array([[257, 0, 0]], np.uint16)  # 1 px, then two holes
        >>> predicted = np.array([[999, 641, 0]], np.uint16)  # 2.5 px where it predicts
        >>> depthloop.fill_holes(measured, predicted)
        array([[257, 641,   0]], dtype=uint16)
    """
    if measured.shape != predicted.shape:
        raise ValueError(f"measured {measured.shape} and predicted {predicted.shape} differ")
    return np.where(measured > 0, measured, predicted)
