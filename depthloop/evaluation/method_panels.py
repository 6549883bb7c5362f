"""The panels of an evaluate stage: a frame's RGB, its measured map, fills and ground truth.

``method_panel`` draws one method's fill of one frame; ``all_methods_panel`` one frame with
every method's fill, tiled; ``write_panels`` writes them all or none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.evaluation.metrics import (
    FrameInputs,
)
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import (
    encode_disparity,
    resize_disparity,
    resize_rgb,
    write_png,
)
from depthloop.io.panels import colour_range, panel


def method_panel(
    rgb: np.ndarray, measured: np.ndarray, base: FrameInputs, name: str, filled: np.ndarray
) -> np.ndarray:
    """RGB | measured | the method's fill (| ground truth), coloured by the measured range."""
    maps = {"measured": measured, name: filled}
    if base.ground_truth is not None:
        maps["ground truth"] = encode_disparity(base.ground_truth, base.ground_truth_valid)
    return panel(rgb, maps, colour_range(measured))


PANEL_COLUMNS = 4  # tiles per row of a frame's panel of every method
PANEL_TILE_WIDTH = 480  # wider frames are drawn smaller (nearest), so a panel stays ~1 MB
# panels are written once and kept in git: zlib's default level, not the fast one the fills'
# maps are written at: about half the size, for a write that happens once
PANEL_PNG_COMPRESSION = 6


def all_methods_panel(
    rgb: np.ndarray, measured: np.ndarray, base: FrameInputs, fills: dict[str, np.ndarray]
) -> np.ndarray:
    """RGB, measured, every method's fill and the ground truth of one frame, in rows of
    PANEL_COLUMNS tiles at most PANEL_TILE_WIDTH wide, all coloured by the measured range."""
    maps = {"measured": measured} | fills
    if base.ground_truth is not None:
        maps["ground truth"] = encode_disparity(base.ground_truth, base.ground_truth_valid)
    height, width = measured.shape
    if width > PANEL_TILE_WIDTH:
        size = (PANEL_TILE_WIDTH, round(height * PANEL_TILE_WIDTH / width))
        rgb = resize_rgb(rgb, *size)
        maps = {name: resize_disparity(codes, *size) for name, codes in maps.items()}
        measured = maps["measured"]
    vmax = colour_range(measured)
    tiles = [panel(rgb, {}, vmax)] + [
        panel(rgb, {name: codes}, vmax)[:, rgb.shape[1] :] for name, codes in maps.items()
    ]
    blank = np.full_like(tiles[0], 255)
    tiles += [blank] * (-len(tiles) % PANEL_COLUMNS)
    rows = [np.hstack(tiles[i : i + PANEL_COLUMNS]) for i in range(0, len(tiles), PANEL_COLUMNS)]
    return np.vstack(rows)


def write_panels(panels_dir: Path, panels: dict[str, np.ndarray]) -> None:
    """Write one ``{method}.png`` per method, all or none."""
    with atomic_dir(panels_dir) as tmp:
        for name, image in panels.items():
            write_png(tmp / f"{name}.png", image, PANEL_PNG_COMPRESSION)
