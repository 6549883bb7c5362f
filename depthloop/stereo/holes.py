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


# the kinds of hole ``kind_map`` tells apart, by code (0: a measured pixel)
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


def hole_runs(
    disparity: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The runs of holes along the rows, in raster order: (length, value before, value after,
    empty row) of each run, a missing side NaN, the runs of a row without any measurement
    flagged empty. ``np.repeat(..., length)`` gives each hole's value in the raster order of
    ``np.flatnonzero(~valid)``; the row fills (``runs_background``, ``runs_interpolation``)
    are per-run values repeated."""
    height, width = valid.shape
    # hole runs never cross rows: each row padded by a measured column either side; the 1-D
    # diff of the flat frame finds them several times faster than a 2-D nonzero
    holes = np.zeros((height, width + 2), np.int8)
    np.logical_not(valid, out=holes[:, 1:-1].view(np.bool_))
    step = np.diff(holes.ravel())  # +1 where a run starts, -1 one past where it ends
    starts, ends = np.flatnonzero(step == 1), np.flatnonzero(step == -1)
    rows = starts // (width + 2)
    first, end = starts - rows * (width + 2), ends - rows * (width + 2)  # columns in the row
    flat, offsets, missing = disparity.ravel(), rows * width, np.float32(np.nan)
    has_before, has_after = first > 0, end < width
    before = np.where(has_before, flat.take(offsets + np.maximum(first - 1, 0)), missing)
    after = np.where(has_after, flat.take(offsets + np.minimum(end, width - 1)), missing)
    return end - first, before, after, ~(has_before | has_after)


def grey_image(rgb: np.ndarray) -> np.ndarray:
    """The mean of the channels of uint8 RGB, float32 (H, W): the values of
    ``rgb.astype(np.float32).mean(axis=2)`` (the sum is exact), in place in half the time."""
    grey = rgb[:, :, 0].astype(np.float32)
    grey += rgb[:, :, 1]
    grey += rgb[:, :, 2]
    grey /= np.float32(3)
    return grey


def grey_gradient(rgb: np.ndarray) -> np.ndarray:
    """Per-pixel grey-level gradient magnitude (float32, grey levels per px) of uint8 RGB."""
    grey = grey_image(rgb)
    # central differences: the 3-tap derivative, the same scale as one grey level per px
    gx = np.zeros_like(grey)
    gy = np.zeros_like(grey)
    np.subtract(grey[:, 2:], grey[:, :-2], out=gx[:, 1:-1])
    np.subtract(grey[2:], grey[:-2], out=gy[1:-1])
    gx *= np.float32(0.5)
    gy *= np.float32(0.5)
    return np.hypot(gx, gy, out=gx)


def grey_gradient_at(grey: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """``grey_gradient`` at the ``pixels`` (flat indices) of the ``grey_image`` ``grey`` only:
    the same float32 values, from each pixel's four neighbours."""
    height, width = grey.shape
    flat = grey.ravel()
    rows, columns = np.divmod(pixels, width)
    inner_x = (columns > 0) & (columns < width - 1)
    inner_y = (rows > 0) & (rows < height - 1)
    gx = flat.take(np.where(inner_x, pixels + 1, pixels)) - flat.take(
        np.where(inner_x, pixels - 1, pixels)
    )
    gy = flat.take(np.where(inner_y, pixels + width, pixels)) - flat.take(
        np.where(inner_y, pixels - width, pixels)
    )
    gx *= np.float32(0.5)
    gy *= np.float32(0.5)
    return np.hypot(gx, gy, out=gx)


def run_means(values: np.ndarray, rows: np.ndarray, starts: np.ndarray, ends: np.ndarray):
    """Mean of ``values`` over each row run (``row_runs``), float64 (one cumulative sum)."""
    sums = np.zeros((values.shape[0], values.shape[1] + 1))
    np.cumsum(values, axis=1, out=sums[:, 1:])
    return (sums[rows, ends] - sums[rows, starts]) / np.maximum(ends - starts, 1)


def occlusion_like_runs(width: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Which runs of holes along a row are occlusion-like, from their width (px) and the
    measurements left (``before``) and right (``after``) of them, NaN where a side has none:
    measured on both sides, the right one nearer than the left (the far side on the left, as
    the left camera sees background the right camera cannot) by a jump as wide as the run,
    within ``OCCLUSION_TOLERANCE_PX`` or ``OCCLUSION_TOLERANCE_SHARE`` of the jump."""
    jump = after - before  # NaN where a side is missing: never an occlusion
    tolerance = np.maximum(OCCLUSION_TOLERANCE_PX, OCCLUSION_TOLERANCE_SHARE * jump)
    with np.errstate(invalid="ignore"):
        return (jump >= MIN_OCCLUSION_JUMP_PX) & (np.abs(width - jump) <= tolerance)


def occlusion_at_holes(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Whether each hole lies in an occlusion-like run (``occlusion_like_runs``), from the map
    alone: bool, one per hole in the raster order of ``np.flatnonzero(~valid)``."""
    length, before, after, _ = hole_runs(disparity, valid)
    return np.repeat(occlusion_like_runs(length, before, after), length)


def classify_runs(
    length: np.ndarray, before: np.ndarray, after: np.ndarray, textureless: np.ndarray
) -> np.ndarray:
    """The kind of each row run of holes (uint8 codes of ``HOLE_KINDS``) from its ``hole_runs``
    (length, the measurement before and after it, NaN where there is none) and whether the left
    view is ``textureless`` over it (bool): the rules of ``kinds_per_run``, in their order (the band
    over an occlusion-like run over a textureless one)."""
    kinds = np.where(textureless, TEXTURELESS, OTHER).astype(np.uint8)
    kinds[occlusion_like_runs(length, before, after)] = OCCLUSION
    kinds[np.isnan(before)] = BAND  # no measurement left of the run: it starts the row
    return kinds


def kinds_per_run(
    disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kind of each row run of holes (uint8 codes of ``HOLE_KINDS``), with the runs
    (``row_runs``: rows, starts, ends, in raster order), from the map and the left view alone.

    ``BAND``: the run has no measurement left of it (``left_band``). ``OCCLUSION``: the
    measurement right of the run is nearer than the one left of it (the far side on the left,
    as the left camera sees background the right camera cannot) by a jump as wide as the run.
    ``TEXTURELESS``: the left view's mean gradient over the run is below
    ``TEXTURELESS_GRADIENT``. ``OTHER``: the rest (thin structures, gaps in a nearer object,
    speckle, the right border). ``disparity`` float32 px, ``valid`` bool, ``rgb`` uint8
    (H, W, 3), all the same size.
    """
    rows, starts, ends = row_runs(~valid)
    flat = run_means(grey_gradient(rgb), rows, starts, ends) < TEXTURELESS_GRADIENT
    # the same runs in the same raster order, with the measurement either side of each
    kinds = classify_runs(*hole_runs(disparity, valid)[:3], flat)
    return kinds, rows, starts, ends


def kinds_per_hole(disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Each hole's kind (``kinds_per_run``), one per hole in the raster order of
    ``np.flatnonzero(~valid)``."""
    kinds, _, starts, ends = kinds_per_run(disparity, valid, rgb)
    return np.repeat(kinds, ends - starts)


def kinds_of_asked_holes(
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray,
    holes: np.ndarray,
    asked: np.ndarray,
) -> np.ndarray:
    """``kinds_per_hole`` at the ``asked`` holes only (int positions, rising, in the raster
    order of ``holes``, the flat indices of every hole): uint8, one per asked hole. Only the
    runs holding them are told apart, and the textureless test is summed over the pixels of
    those the other tests leave open: on a 2048x1024 frame about half the time of
    ``kinds_per_hole``."""
    length, before, after, _ = hole_runs(disparity, valid)
    ends = np.cumsum(length)
    # each asked hole's run: rising with the holes, so its distinct values need no sort
    run_of = np.searchsorted(ends, asked, side="right")
    new_run = np.ones(run_of.size, bool)
    np.not_equal(run_of[1:], run_of[:-1], out=new_run[1:])
    runs, which = run_of[new_run], np.cumsum(new_run) - 1
    length, before, after = length[runs], before[runs], after[runs]
    # the textureless test only where the band and the occlusion test leave it to decide
    textureless = np.zeros(runs.size, bool)
    open_runs = np.flatnonzero(~(np.isnan(before) | occlusion_like_runs(length, before, after)))
    sizes = length[open_runs]
    if sizes.size:
        first = holes[ends[runs[open_runs]] - sizes]  # flat index of each run's first pixel
        within = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        gradient = grey_gradient_at(grey_image(rgb), np.repeat(first, sizes) + within)
        means = np.add.reduceat(gradient.astype(np.float64), np.cumsum(sizes) - sizes) / sizes
        textureless[open_runs] = means < TEXTURELESS_GRADIENT
    return classify_runs(length, before, after, textureless)[which]


def kind_map(disparity: np.ndarray, valid: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Each pixel's kind (uint8 codes of ``HOLE_KINDS``, ``MEASURED`` for measured pixels):
    ``kinds_per_run`` painted over the pixels of each run."""
    kinds, rows, starts, ends = kinds_per_run(disparity, valid, rgb)
    # paint each run's kind over its pixels: +kind at its start, -kind one past its end
    height, width = valid.shape
    paint = np.zeros((height, width + 1), np.int16)
    np.add.at(paint, (rows, starts), kinds.astype(np.int16))
    np.add.at(paint, (rows, ends), -kinds.astype(np.int16))
    return np.cumsum(paint[:, :width], axis=1).astype(np.uint8)


def kind_shares(kinds: np.ndarray) -> dict[str, float]:
    """The share of each kind among the hole pixels of a ``kind_map`` map (0 without holes)."""
    counts = np.bincount(kinds.ravel(), minlength=len(HOLE_KINDS) + 1)[1:]
    total = max(int(counts.sum()), 1)
    return {
        name: float(count) / total for name, count in zip(HOLE_KINDS.values(), counts, strict=True)
    }
