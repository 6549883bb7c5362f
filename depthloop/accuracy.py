"""The paper's Eq. 3 and the bad-pixel threshold: the measures training and prepare need.

A leaf (NumPy only) below the training loop and the pipeline: ``depthloop.evaluation.metrics``
imports it for every other metric, and editing that file reruns only the stages that score.
"""

from __future__ import annotations

import numpy as np

BAD_PIXEL_PX = 1.0  # a hole pixel more than this far off counts as bad (bad-1px)


def accuracy(target: np.ndarray, predicted: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Eq. 3 for one image: ``100 * (1 - sum|P - P^| / sum P)`` over ``mask`` (default: all).

    NaN when the target sums to zero there (nothing to be accurate about).
    """
    if mask is None:
        mask = np.ones(target.shape, dtype=bool)
    total = float(np.sum(target[mask], dtype=np.float64))
    if total <= 0.0:
        return float("nan")
    error = float(np.sum(np.abs(target[mask] - predicted[mask]), dtype=np.float64))
    return 100.0 * (1.0 - error / total)
