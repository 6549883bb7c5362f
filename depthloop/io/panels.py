"""Side-by-side PNG panels (RGB | measured | prediction | filled ...) like the paper's figures."""

from __future__ import annotations

import cv2
import numpy as np

from depthloop.io.cityscapes import decode_disparity

LABEL_HEIGHT = 18  # px strip above each tile for its name
HOLE_COLOUR = (0, 0, 0)  # holes are black, as in the paper's figures
DISPARITY_PERCENTILE = 99.5  # colour range: robust maximum of the measured disparity
PANEL_ENTRIES = ("*.png",)  # what a folder of panels holds: an existing one may be replaced


def colourise(codes: np.ndarray, vmax: float) -> np.ndarray:
    """Disparity codes -> RGB (magma colour map, near = bright), holes black."""
    disparity, valid = decode_disparity(codes)
    scaled = np.clip(disparity / max(vmax, 1e-6) * 255.0, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_MAGMA), cv2.COLOR_BGR2RGB)
    return np.where(valid[..., None], rgb, np.array(HOLE_COLOUR, dtype=np.uint8))


def colour_range(codes: np.ndarray) -> float:
    """A colour-map maximum shared by all tiles of a panel."""
    disparity, valid = decode_disparity(codes)
    return float(np.percentile(disparity[valid], DISPARITY_PERCENTILE)) if valid.any() else 1.0


def panel(rgb: np.ndarray, maps: dict[str, np.ndarray], vmax: float | None = None) -> np.ndarray:
    """Tile the RGB image and each named disparity map in a row, each under its name."""
    if vmax is None:
        vmax = colour_range(next(iter(maps.values())))
    tiles = {"rgb": rgb} | {name: colourise(codes, vmax) for name, codes in maps.items()}
    labelled = []
    for name, tile in tiles.items():
        strip = np.full((LABEL_HEIGHT, tile.shape[1], 3), 255, dtype=np.uint8)
        cv2.putText(strip, name, (4, LABEL_HEIGHT - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1)
        labelled.append(np.vstack([strip, tile]))
    return np.hstack(labelled)
