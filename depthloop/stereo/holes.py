"""The geometry of a disparity map's holes, and the views a stereo fill has of them.

A matcher searching ``D`` disparities leaves the first columns of every row unmeasured (the
left-border band); the rest of the holes lie between measurements. Fills, the guided filler's
encoding, the evaluation and the command all ask these questions here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RIGHT_VIEWS = "rightImg8bit"  # the Cityscapes folder of the right camera's images


def left_band(valid: np.ndarray) -> np.ndarray:
    """Holes with no measurement left of them on their row: the matcher's left-border band."""
    return ~np.maximum.accumulate(valid, axis=1)


def has_right_views(root: Path) -> bool:
    """Whether the Cityscapes tree at ``root`` has right views (a ``rightImg8bit/`` folder)."""
    return (Path(root) / RIGHT_VIEWS).is_dir()
