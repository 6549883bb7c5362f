"""The geometry of a disparity map's holes, and the views a stereo fill has of them.

A matcher searching ``D`` disparities leaves the first columns of every row unmeasured (the
left-border band); the rest of the holes lie between measurements. Fills, the guided filler's
encoding, the evaluation and the command all ask these questions here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RIGHT_VIEWS = "rightImg8bit"  # the Cityscapes folder of the right camera's images


def band_widths(valid: np.ndarray) -> np.ndarray:
    """How many columns of each row its left-border band holds (int, one per row): those left
    of its first measured pixel, the whole row where it has none."""
    first = np.argmax(valid, axis=1)  # column 0 on a row with none
    has_first = valid[np.arange(valid.shape[0]), first]
    return np.where(has_first, first, valid.shape[1])


def left_band(valid: np.ndarray) -> np.ndarray:
    """Holes with no measurement left of them on their row: the matcher's left-border band,
    the first ``band_widths`` columns of each row."""
    return np.arange(valid.shape[1])[None, :] < band_widths(valid)[:, None]


def has_right_views(root: Path) -> bool:
    """Whether the Cityscapes tree at ``root`` has right views (a ``rightImg8bit/`` folder)."""
    return (Path(root) / RIGHT_VIEWS).is_dir()


# the kinds of hole ``hole_kinds`` tells apart, by code (0: a measured pixel)
MEASURED, BAND, OCCLUSION, TEXTURELESS, OTHER = range(5)
HOLE_KINDS = {BAND: "band", OCCLUSION: "occlusion", TEXTURELESS: "textureless", OTHER: "other"}
# an occlusion's hole is as wide as the disparity jump across it; SGBM's window (5 px) and
# its uniqueness test widen or narrow it by a few pixels, so the width may differ from the
# jump by this many px, or by this share of the jump, whichever is larger
OCCLUSION_TOLERANCE_PX = 3.0
OCCLUSION_TOLERANCE_SHARE = 0.5
MIN_OCCLUSION_JUMP_PX = 1.0  # a jump smaller than this is noise on one surface, not an edge
# mean grey-level gradient (Sobel magnitude / 8, grey levels per px) over a hole below which
# the matcher had no texture to match: SGBM's textureless failures
TEXTURELESS_GRADIENT = 4.0


def row_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runs of True along each row of ``mask``: (row, first column, end column) int arrays,
    in raster order (end is one past the run's last pixel)."""
    height, width = mask.shape
    padded = np.zeros((height, width + 2), np.int8)
    padded[:, 1:-1] = mask
    step = np.diff(padded, axis=1)  # +1 where a run starts, -1 one past where it ends
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)  # the same rows in the same order: runs alternate
    return rows, starts, ends


def grey_gradient(rgb: np.ndarray) -> np.ndarray:
    """Per-pixel grey-level gradient magnitude (float32, grey levels per px) of uint8 RGB."""
    grey = rgb.astype(np.float32).mean(axis=2)
    # central differences: the 3-tap derivative, the same scale as one grey level per px
    gx = np.zeros_like(grey)
    gy = np.zeros_like(grey)
    gx[:, 1:-1] = (grey[:, 2:] - grey[:, :-2]) / 2
    gy[1:-1] = (grey[2:] - grey[:-2]) / 2
    return np.hypot(gx, gy)


def run_means(values: np.ndarray, rows: np.ndarray, starts: np.ndarray, ends: np.ndarray):
    """Mean of ``values`` over each row run (``row_runs``), float64 (one cumulative sum)."""
    sums = np.zeros((values.shape[0], values.shape[1] + 1))
    np.cumsum(values, axis=1, out=sums[:, 1:])
    return (sums[rows, ends] - sums[rows, starts]) / np.maximum(ends - starts, 1)


def occlusion_runs(
    disparity: np.ndarray, rows: np.ndarray, starts: np.ndarray, ends: np.ndarray
) -> np.ndarray:
    """Which row runs of holes (``row_runs(~valid)``) are occlusion-like: measured on both
    sides, the measurement right of the run nearer than the one left of it (the far side on the
    left, as the left camera sees background the right camera cannot) by a jump as wide as the
    run, within ``OCCLUSION_TOLERANCE_PX`` or ``OCCLUSION_TOLERANCE_SHARE`` of the jump."""
    width = disparity.shape[1]
    inside = (starts > 0) & (ends < width)  # measured on both sides
    near_left = disparity[rows, np.maximum(starts - 1, 0)]
    near_right = disparity[rows, np.minimum(ends, width - 1)]
    jump = near_right - near_left
    tolerance = np.maximum(OCCLUSION_TOLERANCE_PX, OCCLUSION_TOLERANCE_SHARE * jump)
    return inside & (jump >= MIN_OCCLUSION_JUMP_PX) & (np.abs(ends - starts - jump) <= tolerance)


def paint_runs(
    shape: tuple[int, ...], rows: np.ndarray, starts: np.ndarray, ends: np.ndarray, values
) -> np.ndarray:
    """Each pixel of the row runs (``row_runs``) set to its run's value (int), 0 elsewhere:
    +value at each run's start and -value one past its end, summed along the rows."""
    height, width = shape
    paint = np.zeros((height, width + 1), np.int16)
    np.add.at(paint, (rows, starts), values)
    np.add.at(paint, (rows, ends), -values)
    return np.cumsum(paint[:, :width], axis=1)


def occlusion_holes(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The holes of occlusion-like row runs (``occlusion_runs``), from the map alone: bool."""
    rows, starts, ends = row_runs(~valid)
    occlusion = occlusion_runs(disparity, rows, starts, ends).astype(np.int16)
    return paint_runs(valid.shape, rows, starts, ends, occlusion) > 0


def hole_kinds(disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Each pixel's kind (uint8 codes of ``HOLE_KINDS``, ``MEASURED`` for measured pixels),
    from the map and the left view alone, one row run of holes at a time.

    ``BAND``: the run has no measurement left of it (``left_band``). ``OCCLUSION``: the
    measurement right of the run is nearer than the one left of it (the far side on the left,
    as the left camera sees background the right camera cannot) by a jump as wide as the run.
    ``TEXTURELESS``: the left view's mean gradient over the run is below
    ``TEXTURELESS_GRADIENT``. ``OTHER``: the rest (thin structures, speckle, the right border).
    ``disparity`` float32 px, ``valid`` bool, ``rgb`` uint8 (H, W, 3), all the same size.
    """
    rows, starts, ends = row_runs(~valid)
    kinds = np.full(rows.shape, OTHER, np.uint8)
    flat = run_means(grey_gradient(rgb), rows, starts, ends) < TEXTURELESS_GRADIENT
    kinds[flat] = TEXTURELESS
    kinds[occlusion_runs(disparity, rows, starts, ends)] = OCCLUSION
    kinds[starts == 0] = BAND
    return paint_runs(valid.shape, rows, starts, ends, kinds.astype(np.int16)).astype(np.uint8)


def kind_shares(kinds: np.ndarray) -> dict[str, float]:
    """The share of each kind among the hole pixels of a ``hole_kinds`` map (0 without holes)."""
    counts = np.bincount(kinds.ravel(), minlength=len(HOLE_KINDS) + 1)[1:]
    total = max(int(counts.sum()), 1)
    return {
        name: float(count) / total for name, count in zip(HOLE_KINDS.values(), counts, strict=True)
    }
