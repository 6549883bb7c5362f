"""Fills that read the right view as well: the left-border band re-measured, then a classical
fill of what is left, and another surface nearby where the right view shows it.

A matcher searching ``D`` disparities leaves the first columns of every row unmeasured: OpenCV's
StereoSGBM gives no disparity at a column below its search range, whatever the scene. Yet a
pixel at column ``x`` whose disparity ``d`` is at most ``x`` is visible in the right view, at
``x - d``: only the matcher's window of candidates fell off the image. ``remeasure_band``
matches the band again with the project's SGBM (``depthloop.stereo.matcher``) on the pair
padded on the left by the search range, and keeps a new disparity only where its match lies
inside the right image, SGBM's own checks (uniqueness, left-right, texture) pass and it agrees
with the map's own measurements (``consistent_with_map``: inside the frame's measured range, and
in order with the first measurement right of it on its row). The rest of the band (surfaces the
right camera does not see, matches the map contradicts) and every other hole are left to the
classical fill, as is a whole map smaller than the matcher's window. At the holes between
measurements the right view tells whether a surface behind both row neighbours (seen through a
gap) or in front of both (a thin one the matcher lost) is there (``nearby_surface_at_holes``).

Both steps trust the right view only where it is the left one's pair: ``views_disagree`` looks
at the map's own measurements in the two views, and a pair they contradict (the views swapped,
another frame's right view) is filled from the map alone (``fill_background``), with the
reason, instead of from matches a wrong view would make.

On the real frames of ``evaluate_real`` each step lowers the band's and the whole fill's hole
error against the background fill's, under every matcher (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from depthloop.fill.classical import fill_background
from depthloop.stereo.holes import OTHER, band_widths, kinds_of_asked_holes
from depthloop.stereo.matcher import SGBM_LR_MAX_DIFF_PX, measure_disparity

StereoFill = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
# a stereo fill's second half: (filled, the holes that took another surface nearby)
StereoCompletion = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]
]

SEARCH_STEP_PX = 16  # StereoSGBM's search range is a multiple of 16
# the search range: the frame's largest measured disparity plus this, rounded up to the step
SEARCH_MARGIN_PX = 2.0
MATCH_BLOCK_SIZE = 5  # the SGBM window of the project's own measurement
# SGBM's paths run along the rows: the band is matched on a crop this far past the columns it
# keeps, so the crop's right edge does not reach back into them
CROP_MARGIN_PX = 32
# band pixels are matched again up to this many search ranges from the left border: past the
# first range the matcher had every candidate, yet the tighter range taken from the frame's own
# measurements still finds some. Past four ranges the shifted camera gained nothing more, the
# street and real frames nothing at all, and a frame whose band spans whole rows took several
# times longer (docs/history.md).
BAND_SEARCH_RANGES = 4
# OpenCV's SGBM (full 5-path mode) runs on one core: the crop is matched in strips of rows, in
# threads, each strip with more rows above so that its paths start outside the rows it keeps.
# Its one pass runs down the image (paths from the left, above-left, above and above-right,
# and along the row from the right), so the rows below reach a strip only through the match
# window and the texture test's blur: a few rows. The result depends on the strips, never on
# the thread count, and agrees with one whole match at all but a few pixels, within SGBM's
# sub-pixel noise. Each strip is matched only as wide as its own rows' bands need
# (``measure_in_strips``' ``row_columns``), which saves CPU and moves no score
# (docs/history.md).
STRIP_ROWS = 128
STRIP_OVERLAP_ABOVE = 16
STRIP_OVERLAP_BELOW = 8
# a band match is kept only within the frame's measured disparities widened by this much: the
# search range reaches up to a step past the largest measurement, and a match out there (or far
# below the smallest) contradicts every measurement of the frame; SGBM's sub-pixel error is
# well below it
BAND_RANGE_MARGIN_PX = 2.0
# ... and only if its match in the right view lies left of the match of the first measured pixel
# right of it on its row (the ordering constraint: a point that would land at or right of it
# is hidden behind that nearer surface), give or take SGBM's own left-right tolerance
BAND_ORDER_TOLERANCE_PX = float(SGBM_LR_MAX_DIFF_PX)

# A hole of the other kinds (``depthloop.stereo.holes.kinds_per_run``: not the band, not
# occlusion-like, not textureless) may hold another surface than either of its row neighbours:
# a farther one seen through a gap in a nearer object (between the spokes of a wheel, the tubes
# of a frame), or a nearer thin one the matcher lost (a spoke, a cable). On the real frames a
# share of these holes' pixels lie far behind both neighbours or in front of both, most of the
# default's error there, and the background fill (the farther neighbour) reaches neither.
# ``nearby_surface_at_holes`` offers
# the deepest measurement within ``FARTHER_RADIUS_PX`` and the nearest within
# ``NEARER_RADIUS_PX`` (square windows) and takes the one whose match in the right view costs
# less, where that is below a ``SURFACE_BIAS``-th of the fill's own, over a
# ``2 SURFACE_PATCH_PX + 1`` square patch. Each surface lowered the default's error on the
# real frames under every matcher and left the renders as they were; the values below change
# nothing on the renders and are near the best of a small grid on the real frames, which was
# not tuned further so as not to fit those frames (docs/history.md).
FARTHER_RADIUS_PX = 20
NEARER_RADIUS_PX = 5
SURFACE_BIAS = 1.5
SURFACE_PATCH_PX = 1
SURFACE_MIN_STEP_PX = 1.0  # a candidate less than this from the fill is the same surface
# a patch pixel whose match falls outside the right image: the largest RGB difference
OUTSIDE_COST = 3 * 255.0

# The view check (``views_disagree``): at a measured pixel of a true pair, the right view at the
# measured disparity matches the left patch better than a few pixels either side of it; with a
# right view that is not the left one's pair that holds only by chance, and with the views
# swapped the map's disparities fit the pair mirrored (negative). The shares below sit halfway
# between what correct pairs (real and rendered, every matcher) and wrong ones give, far from
# both.
VIEW_CHECK_PIXELS = 4096  # measured pixels looked at, evenly spread over the map (raster order)
# fewer measured pixels than this are too few to judge the views by: they are trusted
VIEW_CHECK_MIN_PIXELS = 64
# the other disparities tried: this far either side of the measured one, more than the cost
# patch's own width, so a neighbouring match is not the measured one again
VIEW_DECOY_SHIFT_PX = 4.0
# the pair matches when the measured disparity beats both decoys at more than this share of
# the looked-at pixels ...
VIEW_MIN_AGREEMENT = 0.5
# ... and it is swapped when, where disparities are at least the decoy shift, the mirrored
# disparity matches better than the measured one at more than this share
VIEW_MAX_MIRRORED = 0.5
VIEWS_SWAPPED = (
    "its map's disparities come out negative between its views (left and right swapped?): "
    "filled from the map alone (the background fill); give the left view as the left one"
)
VIEWS_MISMATCHED = (
    "its right view does not match its left one at the map's measurements (another frame's "
    "view?): filled from the map alone (the background fill); give the frame's own right view"
)


def consistent_with_map(
    matched: np.ndarray, disparity: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """Where band matches agree with the map's measurements: bool, the shape of ``matched``.

    ``matched`` float32 px for the first ``matched.shape[1]`` columns of the map ``disparity``
    (float32 px) / ``valid`` (bool, at least one pixel). A match ``d`` at column ``x`` agrees
    when it lies within the frame's measured range widened by ``BAND_RANGE_MARGIN_PX``, and
    ``x - d < x_r - d_r + BAND_ORDER_TOLERANCE_PX`` for the first measured pixel ``(x_r, d_r)``
    right of it on its row (a row without one: the range only).
    """
    return _consistent(matched, disparity, band_widths(valid), measured_range(disparity, valid))


def measured_range(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.floating, np.floating]:
    """(smallest, largest) measured disparity of a map with at least one measured pixel, in the
    map's dtype."""
    measured = disparity[valid]
    return measured.min(), measured.max()


def _consistent(
    matched: np.ndarray,
    disparity: np.ndarray,
    widths: np.ndarray,
    extent: tuple[np.floating, np.floating],
) -> np.ndarray:
    """``consistent_with_map`` from the map's ``band_widths`` and ``measured_range``."""
    low = np.float32(extent[0] - BAND_RANGE_MARGIN_PX)
    high = np.float32(extent[1] + BAND_RANGE_MARGIN_PX)
    in_range = (matched >= low) & (matched <= high)
    # each row's first measured pixel, just right of its band: the nearest measurement right
    # of its band pixels (a row without one has a band as wide as the map)
    has_first = widths < disparity.shape[1]
    first = np.where(has_first, widths, 0)
    first_disparity = disparity[np.arange(disparity.shape[0]), first]
    right_of = (first - first_disparity)[:, None] + np.float32(BAND_ORDER_TOLERANCE_PX)
    columns = np.arange(matched.shape[1], dtype=np.float32)[None, :]
    ordered = ~has_first[:, None] | (columns - matched < right_of)
    return in_range & ordered


def search_range(disparity: np.ndarray, valid: np.ndarray) -> int:
    """The SGBM search range (px, a multiple of 16) for a frame: its largest measured disparity
    plus ``SEARCH_MARGIN_PX``, rounded up."""
    return _search_range(float(disparity[valid].max()))


def _search_range(largest_measured: float) -> int:
    """``search_range`` from the map's largest measured disparity."""
    largest = largest_measured + SEARCH_MARGIN_PX
    return SEARCH_STEP_PX * max(1, int(np.ceil(largest / SEARCH_STEP_PX)))


def measure_in_strips(
    left: np.ndarray, right: np.ndarray, search: int, row_columns: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``measure_disparity`` of a rectified pair with a ``search`` px range, in strips of
    ``STRIP_ROWS`` rows matched in OpenCV's threads (``cv2.getNumThreads``).

    With ``row_columns`` (how many of the first columns each row needs, int per row), a strip
    is matched on the first columns its rows need (the most of them; none: not matched) and
    is left unmeasured (0, invalid) right of them. SGBM's cost grows with the columns it
    matches, and a band is as wide as its rows' holes at the left border, so a strip of rows
    whose band is narrow is not matched as wide as the frame's widest band.
    """
    height, width = left.shape[:2]
    needed = np.full(height, width) if row_columns is None else np.minimum(row_columns, width)
    disparity = np.zeros((height, width), np.float32)
    valid = np.zeros((height, width), bool)

    def strip(start: int) -> None:
        columns = int(needed[start : start + STRIP_ROWS].max())
        if columns == 0:
            return
        top, bottom = max(0, start - STRIP_OVERLAP_ABOVE), start + STRIP_ROWS + STRIP_OVERLAP_BELOW
        rows = slice(start - top, start - top + STRIP_ROWS)
        matched, matched_valid = measure_disparity(
            left[top:bottom, :columns], right[top:bottom, :columns], search, MATCH_BLOCK_SIZE
        )
        kept = slice(start, start + STRIP_ROWS)
        disparity[kept, :columns], valid[kept, :columns] = matched[rows], matched_valid[rows]

    with ThreadPoolExecutor(max(1, cv2.getNumThreads())) as pool:
        list(pool.map(strip, range(0, height, STRIP_ROWS)))
    return disparity, valid


def remeasure_band(
    disparity: np.ndarray, valid: np.ndarray, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The frame's (disparity, valid) with its left-border band matched again from the pair.

    ``disparity`` float32 px, ``valid`` bool (at least one pixel), ``left`` / ``right`` the
    rectified uint8 (H, W, 3) views of the same size. Only band pixels (holes with no
    measurement left of them on their row) in the first ``BAND_SEARCH_RANGES`` search ranges
    of columns change; a re-measured one is valid with SGBM's disparity, which is at
    most its column (its match lies inside the right image) and agrees with the map
    (``consistent_with_map``). A map narrower or shorter than ``MATCH_BLOCK_SIZE`` is returned
    as it is.
    """
    if min(valid.shape) < MATCH_BLOCK_SIZE:
        return disparity, valid  # narrower or shorter than SGBM's window: nothing to match
    # the band is a prefix of every row (``left_band``): its columns left of the first
    # measured pixel, the whole row where there is none
    band_width = band_widths(valid)
    widest = int(band_width.max())
    if widest == 0:
        return disparity, valid
    extent = measured_range(disparity, valid)
    pad = _search_range(float(extent[1]))
    kept = min(widest, BAND_SEARCH_RANGES * pad)  # the columns that may be re-measured
    columns = min(valid.shape[1], kept + CROP_MARGIN_PX)
    # the pad repeats each row's first column: nothing in it for SGBM to match
    left_padded, right_padded = (
        cv2.copyMakeBorder(
            np.ascontiguousarray(view[:, :columns]), 0, 0, pad, 0, cv2.BORDER_REPLICATE
        )
        for view in (left, right)
    )
    # each row needs its band (within the kept columns), the crop margin and the pad
    needed = np.where(band_width > 0, pad + np.minimum(band_width, kept) + CROP_MARGIN_PX, 0)
    matched, matched_valid = measure_in_strips(left_padded, right_padded, pad, needed)
    matched, matched_valid = matched[:, pad : pad + kept], matched_valid[:, pad : pad + kept]
    band_columns = np.arange(kept, dtype=np.float32)[None, :]
    visible = matched <= band_columns
    agrees = _consistent(matched, disparity, band_width, extent)
    band = np.arange(kept)[None, :] < band_width[:, None]  # left_band(valid)[:, :kept]
    found = band & matched_valid & visible & agrees
    remeasured = disparity.astype(np.float32)  # a copy: the map is not changed
    remeasured[:, :kept][found] = matched[found]
    now_valid = valid.copy()
    now_valid[:, :kept] |= found
    return remeasured, now_valid


def _measured_window(
    disparity: np.ndarray, valid: np.ndarray, radius: int, deepest: bool
) -> np.ndarray:
    """The smallest (``deepest``) or largest measured disparity within ``radius`` px of each
    pixel (a square window), float32 (H, W); +inf (-inf) where there is none."""
    window = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * radius + 1, 2 * radius + 1))
    none = np.float32(np.inf if deepest else -np.inf)
    holes_at_none = np.where(valid, disparity, none).astype(np.float32)
    # the window clipped at the image's edges: a replicated border adds no value
    extreme = cv2.erode if deepest else cv2.dilate
    return extreme(holes_at_none, window, borderType=cv2.BORDER_REPLICATE)


def deepest_nearby(disparity: np.ndarray, valid: np.ndarray, radius: int) -> np.ndarray:
    """The smallest measured disparity within ``radius`` px of each pixel (a square window),
    float32 (H, W), inf where there is none."""
    return _measured_window(disparity, valid, radius, deepest=True)


def nearest_nearby(disparity: np.ndarray, valid: np.ndarray, radius: int) -> np.ndarray:
    """The largest measured disparity within ``radius`` px of each pixel (a square window),
    float32 (H, W), -inf where there is none."""
    return _measured_window(disparity, valid, radius, deepest=False)


def photometric_cost(
    left: np.ndarray, right: np.ndarray, pixels: np.ndarray, values: np.ndarray
) -> np.ndarray:
    """Sum of |left - right| over RGB and the ``2 SURFACE_PATCH_PX + 1`` square patch around
    each of the ``pixels`` (flat indices) with its disparity ``values`` (px) for the whole
    patch, the right view linearly interpolated along its row; float32, one per pixel. A patch
    pixel whose match falls outside the right image costs ``OUTSIDE_COST``.

    Every patch pixel is a column of (pixels, patch) arrays, read from the flat views in one
    gather each; the patch's costs are summed in its raster order, one float32 sum at a time.
    """
    height, width = left.shape[:2]
    rows, columns = np.divmod(pixels, width)
    span = np.arange(-SURFACE_PATCH_PX, SURFACE_PATCH_PX + 1)
    y = np.clip(rows[:, None] + np.repeat(span, span.size)[None], 0, height - 1)
    x = np.clip(columns[:, None] + np.tile(span, span.size)[None], 0, width - 1)
    matched = x - values[:, None]
    x0 = np.floor(matched).astype(np.intp)
    inside = (x0 >= 0) & (x0 + 1 < width)
    x0 = np.clip(x0, 0, width - 2)
    weight = (matched - x0).astype(np.float32)[..., None]
    rgb = np.arange(3)
    at = ((y * width + x0) * 3)[..., None] + rgb  # (pixels, patch, RGB) in the flat views
    right_flat = right.reshape(-1)
    seen = right_flat.take(at) * (1 - weight) + right_flat.take(at + 3) * weight
    own = left.reshape(-1).take(((y * width + x) * 3)[..., None] + rgb).astype(np.float32)
    channels = np.abs(own - seen)
    difference = channels[..., 0] + channels[..., 1] + channels[..., 2]
    patch = np.where(inside, difference, np.float32(OUTSIDE_COST))
    cost = np.zeros(pixels.size, np.float32)
    for column in patch.T:
        cost += column
    return cost


def views_disagree(
    disparity: np.ndarray, valid: np.ndarray, left: np.ndarray, right: np.ndarray
) -> str | None:
    """Why the right view is not the left one's pair for the map ``disparity`` (float32 px) /
    ``valid`` (bool), or None where it is, or where fewer than ``VIEW_CHECK_MIN_PIXELS``
    pixels are measured (too few to tell).

    At up to ``VIEW_CHECK_PIXELS`` measured pixels (evenly spread), the ``photometric_cost`` of
    the measured disparity is compared with ``VIEW_DECOY_SHIFT_PX`` either side of it and, where
    the disparity is at least that, with its mirror (the disparity negated): ``VIEWS_SWAPPED``
    when the mirror wins at more than ``VIEW_MAX_MIRRORED`` of them and the measured disparity
    beats its decoys at no more than ``VIEW_MIN_AGREEMENT``; ``VIEWS_MISMATCHED`` when only the
    latter holds.
    """
    measured = np.flatnonzero(valid)
    if measured.size < VIEW_CHECK_MIN_PIXELS:
        return None
    count = min(VIEW_CHECK_PIXELS, measured.size)
    pixels = measured[np.linspace(0, measured.size - 1, count).astype(np.intp)]
    values = disparity.ravel()[pixels].astype(np.float32)
    cost = photometric_cost(left, right, pixels, values)
    shift = np.float32(VIEW_DECOY_SHIFT_PX)
    decoys = np.minimum(
        photometric_cost(left, right, pixels, values - shift),
        photometric_cost(left, right, pixels, values + shift),
    )
    if (cost < decoys).mean() > VIEW_MIN_AGREEMENT:
        return None
    far = values >= shift
    mirrored = photometric_cost(left, right, pixels[far], -values[far])
    if far.any() and (mirrored < cost[far]).mean() > VIEW_MAX_MIRRORED:
        return VIEWS_SWAPPED
    return VIEWS_MISMATCHED


def nearby_surface_at_holes(
    disparity: np.ndarray,
    valid: np.ndarray,
    holes: np.ndarray,
    filled: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
) -> np.ndarray:
    """Another surface nearby where the right view shows it, at each of the ``holes`` (flat
    indices, raster order, every hole of the map): float32 (N,) px, NaN where the fill's own
    value ``filled`` ((N,) px) stays.

    A hole of the other kinds (``kinds_of_asked_holes``) has two candidates: the deepest measurement
    within ``FARTHER_RADIUS_PX`` where that is more than ``SURFACE_MIN_STEP_PX`` behind its fill
    (a surface seen through a gap), and the nearest within ``NEARER_RADIUS_PX`` where that is as
    far in front of it (a thin surface the matcher lost). It takes the one with the lower
    ``photometric_cost`` where that cost times ``SURFACE_BIAS`` is below the fill's.
    """
    surface = np.full(holes.size, np.nan, np.float32)
    farther = deepest_nearby(disparity, valid, FARTHER_RADIUS_PX).ravel()[holes]
    nearer = nearest_nearby(disparity, valid, NEARER_RADIUS_PX).ravel()[holes]
    has_farther = farther < filled - SURFACE_MIN_STEP_PX  # never where there is none (inf)
    has_nearer = nearer > filled + SURFACE_MIN_STEP_PX
    asked = np.flatnonzero(has_farther | has_nearer)
    asked = asked[kinds_of_asked_holes(disparity, valid, left, holes, asked) == OTHER]
    if asked.size == 0:
        return surface
    pixels = holes[asked]
    costs = []
    for candidate, has in ((farther, has_farther), (nearer, has_nearer)):
        cost = np.full(asked.size, np.inf, np.float32)  # no such candidate: never taken
        offered = np.flatnonzero(has[asked])
        cost[offered] = photometric_cost(left, right, pixels[offered], candidate[asked][offered])
        costs.append(cost)
    take_nearer = costs[1] < costs[0]
    best = np.where(take_nearer, costs[1], costs[0])
    value = np.where(take_nearer, nearer[asked], farther[asked])
    own_cost = photometric_cost(left, right, pixels, filled[asked])
    taken = best * np.float32(SURFACE_BIAS) < own_cost
    surface[asked[taken]] = value[taken]
    return surface


def complete_stereo_background(
    disparity: np.ndarray, valid: np.ndarray, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The second half of ``fill_stereo_background``, on the map whose band ``remeasure_band``
    matched again: ``fill_background``, and another surface nearby at the holes where the
    right view shows it (``nearby_surface_at_holes``). (filled float32 px, bool (H, W): the
    holes that took such a surface.)"""
    filled = fill_background(disparity, valid)
    holes = np.flatnonzero(~valid)
    surface = nearby_surface_at_holes(disparity, valid, holes, filled.ravel()[holes], left, right)
    taken = ~np.isnan(surface)
    np.put(filled, holes[taken], surface[taken])
    took = np.zeros(valid.shape, bool)
    np.put(took, holes[taken], True)
    return filled, took


def fill_stereo_background(
    disparity: np.ndarray, valid: np.ndarray, left: np.ndarray, right: np.ndarray
) -> np.ndarray:
    """The default fill: the left-border band matched again (``remeasure_band``), then
    ``complete_stereo_background``. Measured pixels bit-exact, re-measured band pixels SGBM's
    disparity, every other hole the farther of its row neighbours, or another surface nearby
    the right view shows (seen through a gap, or thin). Where ``views_disagree``, the
    background fill of the map alone."""
    if views_disagree(disparity, valid, left, right) is not None:
        return fill_background(disparity, valid)
    remeasured = remeasure_band(disparity, valid, left, right)
    return complete_stereo_background(*remeasured, left, right)[0]


STEREO_FILLS: dict[str, StereoFill] = {"stereo_background": fill_stereo_background}
# each stereo fill's second half, on the map whose band was matched again
STEREO_COMPLETIONS: dict[str, StereoCompletion] = {"stereo_background": complete_stereo_background}
