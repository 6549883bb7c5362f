"""Measured pixels hidden like holes: a fill's error where the truth is known on any tree.

Two hidings. ``hide_like_kinds`` hides measured pixels in the kinds and shares of the frame's
own holes (``depthloop.stereo.holes.kind_map``: a fresh left band, the far side of measured
jumps, low-texture pixels, its other holes moved); a fill's error at them says how hard the
tree's holes are for it (``depthloop.fill.level``, the evaluate stages' kinds protocol).
``hide_like_holes`` hides them under another frame's holes, shifted, the frame's own holes grown
sideways, and for some frames a fresh left-border band.
"""

from __future__ import annotations

import cv2
import numpy as np

from depthloop.stereo.holes import (
    HOLE_KINDS,
    TEXTURELESS_GRADIENT,
    grey_gradient,
    kind_map,
    kind_shares,
    row_runs,
)

# hole shapes for the hidden-measurement supervision
MAX_DONOR_SHIFT_FRACTION = 0.25  # a donor's holes move right by up to a quarter of the width

MAX_DONOR_SHIFT_ROWS = 8  # ... and up or down by up to 8 rows

MAX_GROW_LEFT_PX = 9  # own holes grow left (occlusions lie left of foreground edges) ...

MAX_GROW_RIGHT_PX = 4  # ... and a little right

BORDER_BAND_PROBABILITY = 0.3  # share of frames that also get a fresh left-border band

BORDER_BAND_PX = (12, 40)  # its width range at 240 px: SGBM's left band is max_disparity wide

BORDER_BAND_WIDTH_PX = 240  # ... scaled with the frame's width

BORDER_COLUMN_VALID = 0.5  # the frame's own left band ends at the first column half measured

MIN_KEPT_FRACTION = 0.25  # a hole shape is added only while this share of measurements stays


def grow_sideways(holes: np.ndarray, left: int, right: int) -> np.ndarray:
    """``holes`` dilated by ``left`` pixels to the left and ``right`` pixels to the right."""
    grown = holes.copy()
    for step in range(1, left + 1):
        grown[:, :-step] |= holes[:, step:]
    for step in range(1, right + 1):
        grown[:, step:] |= holes[:, :-step]
    return grown


def hide_like_holes(
    valid: np.ndarray, donor_valid: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The measured pixels of ``valid`` to hide, in shapes like real stereo holes.

    Another frame's holes, moved; then the frame's own holes grown sideways and a left-border
    band, each only while at least MIN_KEPT_FRACTION of the measured pixels stays visible.
    """
    height, width = valid.shape
    shift_x = int(rng.integers(0, max(1, int(width * MAX_DONOR_SHIFT_FRACTION))))
    shift_y = int(rng.integers(-MAX_DONOR_SHIFT_ROWS, MAX_DONOR_SHIFT_ROWS + 1))
    left = int(rng.integers(1, MAX_GROW_LEFT_PX + 1))
    right = int(rng.integers(0, MAX_GROW_RIGHT_PX + 1))
    band = int(rng.integers(*BORDER_BAND_PX) * width / BORDER_BAND_WIDTH_PX)
    with_band = rng.random() < BORDER_BAND_PROBABILITY
    kept_enough = lambda hide: (valid & ~hide).sum() >= MIN_KEPT_FRACTION * valid.sum()  # noqa: E731
    # another frame's holes, moved so its left band and occlusions land on measured pixels
    hide = np.roll(~donor_valid, (shift_y, shift_x), axis=(0, 1))
    if not kept_enough(hide):
        return np.zeros_like(valid)
    # the frame's own holes grown sideways: the borders the matcher nearly gave up on
    extras = [grow_sideways(~valid, left, right)]
    if with_band:
        # a band just right of the frame's own left-border band: measured pixels with nothing
        # measured to their left, as the border band's holes are
        border = int(np.argmax(valid.mean(axis=0) > BORDER_COLUMN_VALID))
        extras.append(np.broadcast_to(np.arange(width) < border + band, valid.shape))
    for extra in extras:
        if kept_enough(hide | extra):
            hide = hide | extra
    return valid & hide


# hiding in the frame's own kinds of hole (``hide_like_kinds``)
MAX_HIDDEN_OF_MEASURED = 0.3  # at most this share of the measured pixels is hidden

MIN_HIDDEN_OF_MEASURED = 0.05  # ... and at least this share, in a frame with few holes

HIDING_CELL_PX = 24  # masks are picked in cells of this size: blobs, not scattered pixels

MAX_JUMP_SPAN_PX = 3  # a measured jump: the disparity rises across at most this many columns

MIN_HIDDEN_JUMP_PX = 2.0  # ... by at least this much (1 px steps are slanted surfaces)

OTHER_EDGE_PX = 3  # other holes are hidden within this many px of a nearer measurement

GRADIENT_WINDOW_PX = 5  # the SGBM window of the embedded and real data (synthesize.block_size)


def far_of_edges(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Measured pixels with a nearer measurement (by at least MIN_HIDDEN_JUMP_PX) within
    OTHER_EDGE_PX: the far side of thin structures and object borders, where the right camera
    loses the background and the matcher leaves the holes that are neither band nor a clean
    occlusion."""
    size = 2 * OTHER_EDGE_PX + 1
    measured = np.where(valid, disparity, np.float32(0)).astype(np.float32)
    nearest_around = cv2.dilate(measured, np.ones((size, size), np.uint8))  # the local maximum
    return valid & (nearest_around - measured >= MIN_HIDDEN_JUMP_PX)


def measured_jumps(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per pixel, the disparity rise (px, float32) from it to a measured pixel at most
    ``MAX_JUMP_SPAN_PX`` to its right, where it is measured and the rise is at least
    ``MIN_HIDDEN_JUMP_PX``; 0 elsewhere. The pixel is the far side of a near surface's left
    edge: the left camera sees it, the right camera would see the near surface there."""
    jump = np.zeros(valid.shape, np.float32)
    for span in range(1, MAX_JUMP_SPAN_PX + 1):
        both = valid[:, :-span] & valid[:, span:]
        rise = np.where(both, disparity[:, span:] - disparity[:, :-span], np.float32(0))
        jump[:, :-span] = np.maximum(jump[:, :-span], rise)
    return np.where(jump >= MIN_HIDDEN_JUMP_PX, jump, np.float32(0))


def would_be_occluded(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Pixels on the far side of every measured jump, as many columns left of its edge
    (inclusive) as the jump is wide: where the right camera would be occluded, were the jump
    real. A jump smeared over a few pixels (``measured_jumps`` marks each) counts once, at its
    last pixel, with its largest rise."""
    height, width = valid.shape
    jump = measured_jumps(disparity, valid)
    rows, starts, ends = row_runs(jump > 0)
    if rows.size == 0:
        return np.zeros_like(valid)
    # the largest rise of each run: the stretch from its start to the next run's start holds
    # only this run's rises and zeros
    rise = np.maximum.reduceat(jump.ravel(), rows * width + starts)
    edge = ends - 1
    first = np.maximum(edge + 1 - np.rint(rise).astype(np.int64), 0)
    paint = np.zeros((height, width + 1), np.int32)
    np.add.at(paint, (rows, first), 1)
    np.add.at(paint, (rows, edge + 1), -1)
    return np.cumsum(paint[:, :width], axis=1) > 0


def new_band(valid: np.ndarray, width_px: int) -> np.ndarray:
    """The first ``width_px`` measured columns of every row, from its first measurement: pixels
    with nothing measured left of them once hidden, as the matcher's left band."""
    first = np.argmax(valid, axis=1)[:, None]
    columns = np.arange(valid.shape[1])[None]
    return valid & (columns < first + width_px)


def cells(shape: tuple[int, int]) -> np.ndarray:
    """Each pixel's cell of ``HIDING_CELL_PX`` (int index, raster order of cells)."""
    rows = np.arange(shape[0]) // HIDING_CELL_PX
    columns = np.arange(shape[1]) // HIDING_CELL_PX
    return rows[:, None] * (columns[-1] + 1) + columns[None]


def strips(mask: np.ndarray) -> np.ndarray:
    """Each pixel's connected piece of ``mask`` (8-connected; int labels, 0 outside)."""
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return np.asarray(labels, np.int64)


def pick_pieces(
    mask: np.ndarray, pieces: np.ndarray, budget: int, rng: np.random.Generator
) -> np.ndarray:
    """``mask`` in random pieces (an int label per pixel: ``cells`` or ``strips``) until about
    ``budget`` pixels are taken."""
    if budget <= 0 or not mask.any():
        return np.zeros_like(mask)
    cell = pieces
    counts = np.bincount(cell[mask], minlength=int(cell.max()) + 1)
    order = rng.permutation(np.nonzero(counts)[0])
    taken = order[np.cumsum(counts[order]) - counts[order] < budget]  # the last may overshoot
    chosen = np.zeros(counts.shape, bool)
    chosen[taken] = True
    return mask & chosen[cell]


def hide_like_kinds(
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray,
    rng: np.random.Generator,
    shares: dict[str, float] | None = None,
    kinds: np.ndarray | None = None,
) -> np.ndarray:
    """The measured pixels of ``valid`` to hide, in the kinds of hole of the frame
    (``depthloop.stereo.holes.kind_map``) and in their shares (``shares``: e.g. a whole
    tree's ``kind_shares``; default the frame's own). ``kinds``: the frame's ``kind_map``, if
    the caller has them already.

    As many pixels as the frame has holes (between MIN_ and MAX_HIDDEN_OF_MEASURED of its
    measurements) split by kind: a fresh left band right of the frame's own (band); whole
    strips on the far side of measured disparity jumps, as wide as the jump (occlusion);
    measured pixels of low gradient (textureless) and pixels on the far side of measured depth
    steps (other), in random cells of HIDING_CELL_PX. A kind with too few candidates hides what it
    has.
    """
    height, width = valid.shape
    measured = int(valid.sum())
    kinds = kind_map(disparity, valid, rgb) if kinds is None else kinds
    shares = shares or kind_shares(kinds)
    holes = int((~valid).sum())
    total = np.clip(holes, MIN_HIDDEN_OF_MEASURED * measured, MAX_HIDDEN_OF_MEASURED * measured)
    budget = {name: int(total * shares.get(name, 0.0)) for name in HOLE_KINDS.values()}
    flat = smoothed_gradient(rgb) < TEXTURELESS_GRADIENT
    grid = cells(valid.shape)
    occluded = valid & would_be_occluded(disparity, valid)
    candidates = {
        "occlusion": (occluded, strips(occluded)),  # whole strips along an edge, as real ones
        "textureless": (valid & flat, grid),
        "other": (far_of_edges(disparity, valid), grid),
    }
    hide = new_band(valid, -(-budget["band"] // height))
    for name, (candidate, pieces) in candidates.items():
        hide |= pick_pieces(candidate & ~hide, pieces, budget[name], rng)
    return valid & hide


def smoothed_gradient(rgb: np.ndarray) -> np.ndarray:
    """The left view's grey gradient (``grey_gradient``) averaged over a matching window:
    what decides whether the matcher had texture at a pixel."""
    return cv2.blur(grey_gradient(rgb), (GRADIENT_WINDOW_PX, GRADIENT_WINDOW_PX))


def hide_donor_holes(measured: np.ndarray, donor: np.ndarray) -> np.ndarray:
    """Measured codes with every pixel that is a hole in ``donor`` turned into a hole too."""
    if measured.shape != donor.shape:
        raise ValueError(f"measured {measured.shape} and donor {donor.shape} differ in size")
    return np.where(donor > 0, measured, np.uint16(0)).astype(np.uint16)
