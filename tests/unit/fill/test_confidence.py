"""The classical fills' expected-error table: features, fitting, lookup, the JSON round trip,
and the fillers that give a confidence with it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from depthloop.command.fillers import ExpectedErrors, FillerOptions, make_filler
from depthloop.errors import DepthloopError
from depthloop.fill.candidates import candidate_fills
from depthloop.fill.classical import line_sides
from depthloop.fill.confidence import (
    TABLE_VERSION,
    Bins,
    ConfidenceTable,
    ErrorSums,
    FillTable,
    HoleFeatures,
    candidate_spread,
    fit_table,
    hole_features,
    hole_features_at,
    load_confidence_table,
    scale_from_confidence,
)
from depthloop.fill.filler import (
    CLASSICAL_FILLS,
    classical_filler,
    classical_parts,
)
from depthloop.fill.stereo import STEREO_COMPLETIONS, STEREO_FILLS
from depthloop.io.cityscapes import decode_disparity, encode_disparity

DISTANCE_EDGES = np.array([1.5, 3.5])  # bins: 1 px, 2-3 px, 4+ px from a measurement
GAP_EDGES = np.array([1.0])  # bins: sides within 1 px, sides further apart
SPREAD_EDGES = np.array([1.0])  # bins: the classical fills within 1 px, further apart
BINS = Bins(DISTANCE_EDGES, GAP_EDGES, SPREAD_EDGES)


def test_features_table():
    disparity = np.array([[4, 0, 0, 0, 8], [2, 0, 0, 0, 0]], np.float32)
    features = hole_features(disparity, disparity > 0)
    # row 0: a hole between 4 and 8 (gap 4); row 1: one side only everywhere (NaN)
    np.testing.assert_allclose(features.gap[0, 1:4], [4, 4, 4])
    assert np.isnan(features.gap[1, 1:]).all()
    assert features.distance[0, 2] == pytest.approx(2.0, abs=0.05)  # two columns from 4 and 8
    assert features.distance[0, 1] == pytest.approx(1.0, abs=0.05)
    assert features.distance[0, 0] == 0
    # the classical fills disagree across the jump: the row interpolation is 6 at column 2,
    # the row background 4
    assert features.spread[0, 2] >= 2.0 and np.all(features.spread[disparity > 0] == 0)
    flat = np.full((3, 5), 5.0, np.float32)
    flat[1, 2] = 0  # one hole in a flat surface: every fill says 5
    assert hole_features(flat, flat > 0).spread[1, 2] == 0


def test_features_at_the_holes_are_the_whole_maps_features_there():
    rng = np.random.default_rng(3)
    disparity = rng.uniform(1, 40, (30, 50)).astype(np.float32)
    valid = rng.random((30, 50)) < 0.5
    valid[4] = False  # a row without a measurement: no side either way
    valid[7, :20] = False  # a run from the row's start: one side only
    disparity[~valid] = 0
    holes = np.flatnonzero(~valid)
    candidates = candidate_fills(disparity, valid)[0]
    spread = candidate_spread(candidates)
    whole = hole_features(disparity, valid, spread)
    at = hole_features_at(disparity, valid, holes, spread.ravel()[holes])
    for name in ("distance", "gap", "spread"):
        np.testing.assert_array_equal(getattr(at, name), getattr(whole, name).ravel()[holes])
    # the gap is the one between the row neighbours a scan of every pixel finds
    _, before, _, after = line_sides(disparity, valid, axis=1)
    np.testing.assert_array_equal(at.gap, np.abs(before - after).ravel()[holes])
    # a value of its own in every bin: the lookup at the holes reads the same bins
    two_sided = np.arange(np.prod(BINS.two_sided_shape), dtype=np.float64)
    one_sided = np.arange(np.prod(BINS.one_sided_shape), dtype=np.float64) + 100
    entry = FillTable(
        two_sided.reshape(BINS.two_sided_shape), one_sided.reshape(BINS.one_sided_shape)
    )
    table = ConfidenceTable(BINS, {"background": entry})
    np.testing.assert_array_equal(
        table.expected_error("background", at),
        table.expected_error("background", whole).ravel()[holes],
    )


def test_fit_table_is_each_bins_mean_and_short_bins_take_their_row():
    nan = np.nan
    features = HoleFeatures(
        distance=np.array([[0, 1, 2, 1, 0], [0, 1, 0, 1, 2]], np.float32),
        gap=np.array([[nan, 4, 4, 4, nan], [nan, 0, nan, nan, nan]], np.float32),
        spread=np.array([[0, 0.5, 2, 0.5, 0], [0, 0.5, 0, 3, 3]], np.float32),
    )
    scored = np.array([[0, 1, 1, 1, 0], [0, 1, 0, 1, 1]], bool)
    error = np.array([[0, 1.0, 2.0, 3.0, 0], [0, 0.5, 0, 4.0, 6.0]], np.float32)
    sums = ErrorSums.empty(BINS)
    sums.add(features, error, scored, BINS)
    table = fit_table({"f": sums}, BINS, min_pixels=1).fills["f"]
    # two-sided by (gap, spread): 0.5 within the 0 px gap; 1 and 3 where the fills agree
    # across the 4 px gap, 2 where they do not; an empty bin takes its gap row's mean
    assert table.two_sided.tolist() == [[0.5, 0.5], [2.0, 2.0]]
    # one-sided by (distance, spread): 4 at 1 px, 6 at 2 px; the empty 4+ px row the mean
    assert table.one_sided.tolist() == [[4.0, 4.0], [6.0, 6.0], [2.75, 2.75]]
    short = fit_table({"f": sums}, BINS, min_pixels=2).fills["f"]
    # a one-pixel bin takes its row's mean; a row of one pixel the overall 16.5 / 6
    assert short.two_sided.tolist() == [[2.75, 2.75], [2.0, 2.0]]
    assert short.one_sided.tolist() == [[2.75, 2.75]] * 3
    assert short.remeasured is None and short.nearby_surface is None
    expected = fit_table({"f": sums}, BINS, 1).expected_error("f", features)
    np.testing.assert_allclose(expected[scored], [2.0, 2.0, 2.0, 0.5, 4.0, 6.0])


def test_holes_on_another_surface_nearby_have_an_error_of_their_own():
    features = HoleFeatures(
        distance=np.ones((1, 4), np.float32),
        gap=np.full((1, 4), 8.0, np.float32),
        spread=np.full((1, 4), 8.0, np.float32),
    )
    error = np.array([[10.0, 12.0, 1.0, 2.0]], np.float32)
    seen = np.array([[False, False, True, True]])
    sums = ErrorSums.empty(BINS)
    sums.add(features, error, np.ones((1, 4), bool), BINS, nearby_surface=seen)
    assert (sums.nearby_surface, sums.nearby_surface_count) == (3.0, 2)
    table = fit_table({"f": sums}, BINS, min_pixels=2)
    assert table.fills["f"].nearby_surface == 1.5
    assert table.fills["f"].two_sided[-1, -1] == 11.0  # the bins hold the other pixels only
    expected = table.expected_error("f", features, nearby_surface=seen)
    np.testing.assert_allclose(expected, [[11.0, 11.0, 1.5, 1.5]])
    np.testing.assert_allclose(table.expected_error("f", features), 11.0)
    # fewer than min_pixels on another surface: they take their bins
    assert fit_table({"f": sums}, BINS, min_pixels=3).fills["f"].nearby_surface is None


@pytest.fixture
def table_path(tmp_path):
    """A table for every classical fill: 0 px within 1 px gaps and 0.25 across wider ones
    (whatever the spread), 9 px one-sided, 0.5 matched, 3 on another surface nearby."""
    two = [[0.0, 0.0], [0.25, 0.25]]
    fills = {
        name: {
            "two_sided": two,
            "one_sided": [[9.0, 9.0]] * 3,
            "remeasured": 0.5,
            "nearby_surface": 3.0,
            "hidden_mae": 2.0,
        }
        for name in CLASSICAL_FILLS
    }
    data = {
        "version": TABLE_VERSION,
        "distance_edges": DISTANCE_EDGES.tolist(),
        "gap_edges": GAP_EDGES.tolist(),
        "spread_edges": SPREAD_EDGES.tolist(),
        "fills": fills,
    }
    path = tmp_path / "confidence.json"
    path.write_text(json.dumps(data))
    return path


def test_a_table_round_trips_and_bad_tables_are_named(table_path, tmp_path):
    table = load_confidence_table(table_path)
    again = tmp_path / "again.json"
    again.write_text(json.dumps(table.to_json()))
    loaded = load_confidence_table(again)
    for name in CLASSICAL_FILLS:
        np.testing.assert_array_equal(loaded.fills[name].two_sided, table.fills[name].two_sided)
        assert loaded.fills[name].nearby_surface == table.fills[name].nearby_surface == 3.0
        assert loaded.fills[name].hidden_mae == table.fills[name].hidden_mae == 2.0
    with pytest.raises(DepthloopError, match="missing; run dvc repro calibrate_confidence"):
        load_confidence_table(tmp_path / "none.json")
    data = json.loads(table_path.read_text())
    data["fills"]["nearest"]["one_sided"] = [1.0]  # a layout without the spread
    table_path.write_text(json.dumps(data))
    with pytest.raises(DepthloopError, match="fill nearest: bins"):
        load_confidence_table(table_path)
    table_path.write_text(json.dumps({"version": 0}))
    with pytest.raises(DepthloopError, match=f"version {TABLE_VERSION}, found 0"):
        load_confidence_table(table_path)


def test_classical_fillers_give_the_tables_confidence(table_path):
    disparity = np.array([[4, 0, 0, 0, 8], [5, 0, 5, 0, 0]], np.float32)
    codes = encode_disparity(disparity, disparity > 0)
    table = load_confidence_table(table_path)
    for name in ("nearest", "background", "row_interpolation"):
        plain, confident = classical_filler(name), classical_filler(name, table)
        assert not plain.gives_confidence and confident.gives_confidence
        frame = confident.fill(codes)
        assert np.array_equal(frame.disparity, plain.fill(codes).disparity)  # the same fill
        assert frame.confidence is not None and frame.confidence.dtype == np.float32
        assert np.all(frame.confidence[codes > 0] == 1.0)
        expected = scale_from_confidence(frame.confidence)
        # 0.25 across the 4 px gap, 0 within the 0 px gap, 9 with one side only
        np.testing.assert_allclose(expected[0, 1:4], [0.25, 0.25, 0.25], atol=1e-4)
        np.testing.assert_allclose(expected[1, [1, 3, 4]], [0.0, 9.0, 9.0], atol=1e-4)


def test_make_filler_reads_the_table_and_refuses_one_without_the_fill(table_path):
    filler = make_filler(FillerOptions("background", expected=ExpectedErrors(table_path)))
    assert filler.gives_confidence and filler.name == "background"
    data = json.loads(table_path.read_text())
    del data["fills"]["background"]
    table_path.write_text(json.dumps(data))
    with pytest.raises(DepthloopError, match="holds no entry for the background fill"):
        make_filler(FillerOptions("background", expected=ExpectedErrors(table_path)))


@pytest.fixture
def stereo_pair():
    """A textured plane at 6 px: a left band for the stereo fill to match again, and a hole."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (40, 86, 3), dtype=np.uint8)
    left, right = texture[:, :-6].copy(), texture[:, 6:].copy()
    disparity = np.full((40, 80), 6.0, np.float32)
    valid = np.ones((40, 80), bool)
    valid[:, :20] = False  # the band
    valid[10:20, 40:50] = False  # an interior hole
    return np.where(valid, disparity, 0).astype(np.float32), valid, left, right


@pytest.mark.parametrize("name", list(STEREO_FILLS))
def test_a_stereo_fills_parts_are_its_fill_and_its_matched_pixels(stereo_pair, name):
    disparity, valid, left, right = stereo_pair
    filled, features, remeasured, seen, _ = classical_parts(name, disparity, valid, left, right)
    np.testing.assert_array_equal(filled, STEREO_FILLS[name](disparity, valid, left, right))
    assert name in STEREO_COMPLETIONS and remeasured is not None
    assert seen is not None and not (seen & valid).any()
    assert remeasured[:, :20].mean() > 0.3 and not remeasured[:, 20:].any()
    assert features.distance[15, 45] > 0 and np.all(features.distance[remeasured] == 0)


def test_the_stereo_fills_confidence_states_the_matchers_error_on_matched_pixels(
    stereo_pair, table_path
):
    disparity, valid, left, right = stereo_pair
    codes = encode_disparity(disparity, valid)
    filler = classical_filler("stereo_background", load_confidence_table(table_path))
    assert filler.needs_right and filler.gives_confidence
    frame = filler.fill(codes, left, right)
    remeasured_band = classical_parts("stereo_background", disparity, valid, left, right)[2]
    assert remeasured_band is not None
    expected = scale_from_confidence(frame.confidence)
    np.testing.assert_allclose(expected[remeasured_band], 0.5, atol=1e-4)
    assert np.array_equal(decode_disparity(frame.disparity)[1], np.ones_like(valid))


def test_a_table_at_a_level_states_its_fitted_errors_times_the_level(table_path):
    table = load_confidence_table(table_path)
    features = hole_features(*(lambda d: (d, d > 0))(np.array([[4, 0, 0, 8]], np.float32)))
    leveled = table.at_level(0.5)
    assert (table.level, leveled.level) == (1.0, 0.5)
    np.testing.assert_array_equal(
        leveled.fitted_error("background", features), table.expected_error("background", features)
    )
    np.testing.assert_allclose(
        leveled.expected_error("background", features),
        0.5 * table.expected_error("background", features),
    )
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="must be positive"):
            table.at_level(bad)
