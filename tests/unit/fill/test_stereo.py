"""The left-border band matched again from the right view, the measured range and search range
it is matched in, and the stereo_background fill."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.command.fillers import load_filler
from depthloop.errors import DepthloopError
from depthloop.fill.classical import fill_background
from depthloop.fill.filler import classical_filler
from depthloop.fill.stereo import (
    consistent_with_map,
    fill_stereo_background,
    measure_in_strips,
    measured_range,
    remeasure_band,
    search_range,
)
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.stereo.holes import left_band
from depthloop.stereo.matcher import measure_disparity
from tests.helpers import tiny_guided_checkpoint

WIDTH, HEIGHT = 96, 40
PLANE_PX = 6  # a fronto-parallel textured plane at this disparity
SEARCH_PX = 32  # the measurement's search range: a band about this wide


@pytest.fixture(scope="module")
def pair() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, measured disparity, valid) of a textured plane at PLANE_PX, measured by
    the project's SGBM with a SEARCH_PX range: every row has a left band wider than PLANE_PX."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (HEIGHT, WIDTH + PLANE_PX, 3), dtype=np.uint8)
    left = np.ascontiguousarray(texture[:, :WIDTH])
    right = np.ascontiguousarray(texture[:, PLANE_PX:])  # left column x is right column x - d
    disparity, valid = measure_disparity(left, right, SEARCH_PX, 5)
    return left, right, disparity, valid


def test_the_band_is_matched_again_where_the_right_view_sees_it(pair):
    left, right, disparity, valid = pair
    band = left_band(valid)
    assert band[:, PLANE_PX : SEARCH_PX - 4].all()  # the matcher's band, seen by the right view
    remeasured, now_valid = remeasure_band(disparity, valid, left, right)
    found = now_valid & ~valid
    assert not (found & ~band).any()  # only band pixels change ...
    np.testing.assert_array_equal(remeasured[valid], disparity[valid])  # ... measured ones never
    columns = np.arange(WIDTH)[None, :]
    assert not (found & (columns < PLANE_PX)).any()  # the right view does not see these
    seen = band & (columns >= PLANE_PX + 3)  # clear of the image border's SGBM window
    assert found[seen].mean() > 0.9
    np.testing.assert_allclose(remeasured[found], PLANE_PX, atol=0.5)


def test_stereo_background_is_the_background_fill_of_the_remeasured_map(pair):
    left, right, disparity, valid = pair
    filled = fill_stereo_background(disparity, valid, left, right)
    np.testing.assert_array_equal(filled, fill_background(*remeasure_band(*pair[2:], left, right)))
    np.testing.assert_array_equal(filled[valid], disparity[valid])
    assert np.isfinite(filled).all() and (filled >= 0).all()
    assert np.abs(filled - PLANE_PX)[left_band(valid)].max() <= 0.5  # the band: the plane


def test_a_map_without_a_band_is_left_to_the_background_fill(pair):
    left, right, disparity, valid = pair
    valid = valid.copy()
    valid[:, 0] = True  # every row measured at its first column: no band
    disparity = np.where(valid, np.where(disparity > 0, disparity, PLANE_PX), 0).astype(np.float32)
    remeasured, now_valid = remeasure_band(disparity, valid, left, right)
    assert remeasured is disparity and now_valid is valid
    filled = fill_stereo_background(disparity, valid, left, right)
    np.testing.assert_array_equal(filled, fill_background(disparity, valid))


def test_the_search_range_covers_the_largest_measurement_in_steps_of_16():
    valid = np.ones((2, 2), bool)
    assert search_range(np.full((2, 2), 13.9, np.float32), valid) == 16
    assert search_range(np.full((2, 2), 14.5, np.float32), valid) == 32  # + 2 px of margin
    assert search_range(np.full((2, 2), 0.5, np.float32), valid) == 16


def test_the_filler_reads_both_views_and_names_a_missing_or_mismatched_one(pair):
    left, right, disparity, valid = pair
    filler = classical_filler("stereo_background")
    assert filler.needs_rgb and filler.needs_right and not filler.gives_confidence
    codes = encode_disparity(disparity, valid)
    filled = filler.fill(codes, left, right).disparity
    expected = fill_stereo_background(*decode_disparity(codes), left, right)
    np.testing.assert_array_equal(filled, encode_disparity(expected))
    with pytest.raises(DepthloopError, match="reads the right RGB image; pass right"):
        filler.fill(codes, left)
    with pytest.raises(DepthloopError, match="right RGB 95x40 and disparity 96x40 differ"):
        filler.fill(codes, left, np.ascontiguousarray(right[:, 1:]))


def test_the_guided_filler_takes_the_remeasured_band_when_given_the_right_view(pair, tmp_path):
    left, right, disparity, valid = pair
    filler = load_filler(tiny_guided_checkpoint(tmp_path / "guided.pt"), device="cpu")
    assert filler.reads_right and not filler.needs_right
    codes = encode_disparity(disparity, valid)
    remeasured, now_valid = remeasure_band(disparity, valid, left, right)
    found = now_valid & ~valid
    assert found.sum() > 100
    filled = filler.fill(codes, left, right)
    with_right = filled.disparity
    # re-measured pixels count as measured: SGBM's disparity, confidence 1
    np.testing.assert_array_equal(with_right[found], encode_disparity(remeasured)[found])
    assert (filled.confidence[found] == 1).all() and (filled.confidence[~now_valid] < 1).all()
    np.testing.assert_array_equal(with_right[valid], codes[valid])
    without = filler.fill(codes, left).disparity  # no right view: the band as it was
    assert not np.array_equal(without[found], with_right[found])


def test_strips_give_the_same_match_on_any_thread_count(pair, monkeypatch):
    import cv2

    from depthloop.fill import stereo

    left, right, _, _ = pair
    whole = measure_in_strips(left, right, SEARCH_PX)  # one strip: the frame is 40 rows
    np.testing.assert_array_equal(whole[0], measure_disparity(left, right, SEARCH_PX, 5)[0])
    monkeypatch.setattr(stereo, "STRIP_ROWS", 12)  # 4 strips, the last one shorter
    before = cv2.getNumThreads()
    try:
        matches = []
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            matches.append(measure_in_strips(left, right, SEARCH_PX))
    finally:
        cv2.setNumThreads(before)
    for one, other in zip(*matches, strict=True):
        np.testing.assert_array_equal(one, other)
    assert matches[0][0].shape == whole[0].shape
    assert (matches[0][1] == whole[1]).mean() > 0.95


def test_the_stereo_filler_in_two_halves_gives_the_stereo_fill(pair):
    left, right, disparity, valid = pair
    codes = encode_disparity(disparity, valid)
    filler = classical_filler("stereo_background")
    assert filler.prepare is not None  # the band match: in a tree, in the reading thread
    prepared = filler.start(codes, left, right)
    expected = encode_disparity(fill_stereo_background(*decode_disparity(codes), left, right))
    np.testing.assert_array_equal(filler.finish(prepared).disparity, expected)
    np.testing.assert_array_equal(filler.fill(codes, left, right).disparity, expected)


def test_a_strip_is_matched_on_the_columns_its_rows_need(pair, monkeypatch):
    from depthloop.fill import stereo

    left, right, _, _ = pair
    monkeypatch.setattr(stereo, "STRIP_ROWS", 10)  # 4 strips of 10 rows
    wide = measure_in_strips(left, right, SEARCH_PX)
    needed = np.full(HEIGHT, WIDTH)
    needed[:10] = 0  # the first strip needs nothing: not matched
    needed[10:20] = SEARCH_PX + 20  # the second one its first 52 columns (one row 60)
    needed[15] = SEARCH_PX + 28
    disparity, valid = measure_in_strips(left, right, SEARCH_PX, needed)
    assert disparity.shape == valid.shape == (HEIGHT, WIDTH)
    assert not valid[:10].any() and (disparity[:10] == 0).all()
    assert not valid[10:20, SEARCH_PX + 28 :].any()
    alone = measure_in_strips(left[:, : SEARCH_PX + 28], right[:, : SEARCH_PX + 28], SEARCH_PX)
    np.testing.assert_array_equal(disparity[10:20, : SEARCH_PX + 28], alone[0][10:20])
    # the strips whose rows need every column: the whole match
    np.testing.assert_array_equal(disparity[20:], wide[0][20:])
    np.testing.assert_array_equal(valid[20:], wide[1][20:])


def test_the_band_is_matched_again_within_its_search_ranges_only(pair, monkeypatch):
    from depthloop.fill import stereo

    left, right, disparity, valid = pair
    monkeypatch.setattr(stereo, "BAND_SEARCH_RANGES", 1)
    search = search_range(disparity, valid)
    assert search == 16 and left_band(valid)[:, search:].any()  # the band reaches past it
    _, now_valid = remeasure_band(disparity, valid, left, right)
    found = now_valid & ~valid
    assert found[:, :search].any() and not found[:, search:].any()


# a row of 8 columns: a band of 4, then measurements; (x_r, d_r) = (4, 3.0) on every row
RULE_MAP = np.where(np.arange(8) >= 4, np.float32(3.0), np.float32(0.0))[None, :].repeat(2, 0)
RULE_VALID = RULE_MAP > 0


@pytest.mark.parametrize(
    ("column", "match", "agrees", "why"),
    [
        (3, 3.0, True, "the row's own value"),
        (3, 0.9, False, "below the measured range by more than its margin"),
        (3, 5.0, True, "within the margin above the range"),
        (3, 5.5, False, "above the measured range by more than its margin"),
        (1, 1.0, True, "x - d = 0 < x_r - d_r + 1 = 2: in order"),
        (3, 1.1, True, "x - d = 1.9 < 2: in order, within the margin of the range"),
        (3, 1.0, False, "x - d = 2, not < 2: at or right of the measurement's match"),
    ],
)
def test_a_band_match_agrees_with_the_map_within_its_range_and_in_order(column, match, agrees, why):
    matched = np.zeros((2, 4), np.float32)
    matched[:, column] = match
    assert consistent_with_map(matched, RULE_MAP, RULE_VALID)[0, column] == agrees, why


def test_a_row_without_measurements_is_held_to_the_range_only():
    disparity, valid = RULE_MAP.copy(), RULE_VALID.copy()
    disparity[1], valid[1] = 0, False
    matched = np.full((2, 4), 1.0, np.float32)  # in range; at column 3 of row 0 out of order
    agrees = consistent_with_map(matched, disparity, valid)
    assert not agrees[0, 3] and agrees[1].all()


def test_band_matches_the_map_contradicts_are_left_to_the_background_fill():
    """A 20 px wide pair whose every measurement is 60 px and whose texture matches at 7 px
    in the band: SGBM's 7 px contradicts the map, the background fill's 60 px is kept."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (24, 27, 3), dtype=np.uint8)
    left, right = np.ascontiguousarray(texture[:, :20]), np.ascontiguousarray(texture[:, 7:])
    valid = np.zeros((24, 20), bool)
    valid[:, 12:] = True
    disparity = np.where(valid, 60, 0).astype(np.float32)
    matched, matched_valid = measure_disparity(left, right, 16, 5)  # what SGBM finds there
    assert (np.abs(matched[:, 7:12] - 7) < 0.5)[matched_valid[:, 7:12]].all()
    remeasured, now_valid = remeasure_band(disparity, valid, left, right)
    assert (now_valid == valid).all()
    np.testing.assert_array_equal(fill_stereo_background(disparity, valid, left, right), 60.0)


@pytest.mark.parametrize("shape", [(200, 1), (200, 2), (1, 200), (4, 40), (1, 1)])
def test_maps_smaller_than_the_matchers_window_are_not_matched_again(shape):
    rng = np.random.default_rng(1)
    valid = np.zeros(shape, bool)
    valid[::2, -1] = True
    disparity = np.where(valid, 3, 0).astype(np.float32)
    view = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    remeasured, now_valid = remeasure_band(disparity, valid, view, view)
    assert remeasured is disparity and now_valid is valid
    filled = fill_stereo_background(disparity, valid, view, view)
    np.testing.assert_array_equal(filled, fill_background(disparity, valid))


def test_measured_range_ignores_holes():
    disparity = np.array([[9.0, 1.5, 30.0], [2.5, 0.0, 4.0]], np.float32)
    valid = np.array([[False, True, False], [True, False, True]])
    low, high = measured_range(disparity, valid)
    assert (low, high) == (1.5, 4.0) and low.dtype == np.float32
    assert search_range(disparity, valid) == 16
