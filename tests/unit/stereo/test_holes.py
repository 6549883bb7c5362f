"""Hole kinds from the map alone: the band, occlusions, textureless and other holes; the left
band (``left_band``: holes with no measurement left of them) and its widths (``band_widths``)."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.stereo.holes import (
    BAND,
    MEASURED,
    OCCLUSION,
    OTHER,
    TEXTURELESS,
    band_widths,
    grey_gradient,
    grey_gradient_at,
    grey_image,
    kind_map,
    kind_shares,
    kinds_of_asked_holes,
    kinds_per_hole,
    left_band,
    occlusion_at_holes,
    row_runs,
)

WIDTH = 20


def one_row(left_px: float, right_px: float, start: int, end: int, textured: bool):
    """A 1-row map measured at left_px left of [start, end) and right_px from end on."""
    disparity = np.where(np.arange(WIDTH) < start, left_px, right_px).astype(np.float32)[None]
    valid = np.ones((1, WIDTH), bool)
    valid[0, start:end] = False
    rgb = np.full((1, WIDTH, 3), 100, np.uint8)
    if textured:
        rgb[0, ::3] = 250  # a 150 grey-level step every third pixel: far above the threshold
    return disparity, valid, rgb


def test_row_runs_lists_each_run_once_in_raster_order():
    mask = np.array([[1, 1, 0, 1], [0, 0, 0, 0], [0, 1, 0, 1]], bool)
    rows, starts, ends = row_runs(mask)
    assert rows.tolist() == [0, 0, 2, 2]
    assert starts.tolist() == [0, 3, 1, 3]
    assert ends.tolist() == [2, 4, 2, 4]


@pytest.mark.parametrize(
    ("left_px", "right_px", "start", "end", "textured", "kind"),
    [
        (5.0, 5.0, 0, 4, True, BAND),  # nothing measured left of it
        (10.0, 16.0, 6, 12, True, OCCLUSION),  # far on the left, jump 6 = width 6
        (16.0, 10.0, 6, 12, True, OTHER),  # near on the left: not an occlusion
        (10.0, 30.0, 6, 8, True, OTHER),  # jump 20 over a 2 px hole: too wide a jump
        (10.0, 30.0, 6, 8, False, TEXTURELESS),  # ... on a plain surface
        (10.0, 10.0, 6, 12, False, TEXTURELESS),  # no jump, no texture
        (10.0, 16.0, 6, WIDTH, True, OTHER),  # reaches the right border: no right side
    ],
)
def test_hole_kinds_of_one_run(left_px, right_px, start, end, textured, kind):
    disparity, valid, rgb = one_row(left_px, right_px, start, end, textured)
    kinds = kind_map(disparity, valid, rgb)
    assert kinds.dtype == np.uint8
    assert (kinds[valid] == MEASURED).all()
    assert (kinds[~valid] == kind).all()


def test_occlusion_at_holes_is_the_occlusion_kind_from_the_map_alone():
    """The same holes as ``kind_map``' occlusion kind, one flag per hole in raster order,
    whatever the texture: it reads the map only (``kind_map`` gives a textureless
    occlusion-like hole the occlusion kind too)."""
    rng = np.random.default_rng(1)
    valid = rng.random((16, 40)) < 0.7
    # steps of several px along the rows, so that some holes match their jump in width
    disparity = (rng.integers(1, 6, valid.shape) * 2.0).astype(np.float32)
    rgb = rng.integers(0, 255, (*valid.shape, 3), dtype=np.uint8)
    found = occlusion_at_holes(disparity, valid)
    assert found.dtype == np.bool_ and found.shape == ((~valid).sum(),)
    assert found.any(), "the random map holds occlusion-like holes"
    kinds = kind_map(disparity, valid, rgb).ravel()[np.flatnonzero(~valid)]
    np.testing.assert_array_equal(found, kinds == OCCLUSION)
    for textured in (True, False):
        assert occlusion_at_holes(*one_row(10.0, 16.0, 6, 12, textured)[:2]).all()


def test_band_kind_is_left_band():
    rng = np.random.default_rng(0)
    valid = rng.random((12, 30)) < 0.6
    disparity = rng.uniform(1, 20, valid.shape).astype(np.float32)
    rgb = rng.integers(0, 255, (*valid.shape, 3), dtype=np.uint8)
    kinds = kind_map(disparity, valid, rgb)
    assert ((kinds == BAND) == left_band(valid)).all()
    assert ((kinds == MEASURED) == valid).all()
    shares = kind_shares(kinds)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert shares["band"] == pytest.approx(left_band(valid).sum() / (~valid).sum())


def test_kind_shares_without_holes_are_zero():
    assert set(kind_shares(np.zeros((3, 4), np.uint8)).values()) == {0.0}


def random_map(seed: int, plain_rows: int = 0):
    """A random map with every kind of hole: steps of a few px along the rows (occlusion-like
    runs), holes at the left border, and the first ``plain_rows`` rows of the view grey."""
    rng = np.random.default_rng(seed)
    valid = rng.random((16, 40)) < 0.6
    disparity = (rng.integers(1, 6, valid.shape) * 2.0).astype(np.float32)
    rgb = rng.integers(0, 255, (*valid.shape, 3), dtype=np.uint8)
    rgb[:plain_rows] = 90
    return disparity, valid, rgb


def test_the_grey_image_and_its_gradient_at_pixels_are_the_frame_s():
    _, _, rgb = random_map(2)
    grey = grey_image(rgb)
    np.testing.assert_array_equal(grey, rgb.astype(np.float32).mean(axis=2))
    pixels = np.arange(grey.size)  # the borders included
    np.testing.assert_array_equal(grey_gradient_at(grey, pixels), grey_gradient(rgb).ravel())
    for shape in ((1, 1, 3), (1, 6, 3), (6, 1, 3)):  # no neighbour on an axis: 0 along it
        tiny = np.arange(np.prod(shape), dtype=np.uint8).reshape(shape) * 7
        flat = grey_gradient_at(grey_image(tiny), np.arange(shape[0] * shape[1]))
        np.testing.assert_array_equal(flat, grey_gradient(tiny).ravel())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kinds_of_some_holes_are_their_kinds_in_the_whole_map(seed):
    disparity, valid, rgb = random_map(seed, plain_rows=5)
    holes = np.flatnonzero(~valid)
    every = kinds_per_hole(disparity, valid, rgb)
    np.testing.assert_array_equal(every, kind_map(disparity, valid, rgb).ravel()[holes])
    assert set(np.unique(every)) == {BAND, OCCLUSION, TEXTURELESS, OTHER}
    np.testing.assert_array_equal(
        kinds_of_asked_holes(disparity, valid, rgb, holes, np.arange(holes.size)), every
    )
    some = np.sort(np.random.default_rng(seed).choice(holes.size, holes.size // 4, False))
    np.testing.assert_array_equal(
        kinds_of_asked_holes(disparity, valid, rgb, holes, some), every[some]
    )
    none = kinds_of_asked_holes(disparity, valid, rgb, holes, np.zeros(0, np.intp))
    assert none.shape == (0,) and none.dtype == np.uint8


def test_left_band_is_the_holes_left_of_the_first_measurement():
    valid = np.array([[0, 0, 1, 0, 1], [0, 0, 0, 0, 0], [1, 0, 0, 0, 0]], bool)
    assert left_band(valid).astype(int).tolist() == [
        [1, 1, 0, 0, 0],
        [1, 1, 1, 1, 1],
        [0, 0, 0, 0, 0],
    ]


@pytest.mark.parametrize("seed", range(20))
def test_band_widths_give_the_left_band(seed):
    rng = np.random.default_rng(seed)
    height, width = rng.integers(1, 30, 2)
    valid = rng.random((height, width)) > rng.choice([0.1, 0.5, 0.95])
    valid[rng.integers(height)] = False  # a row without a measurement: all band
    widths = band_widths(valid)
    # the accumulated mask: a hole until the row's first measurement
    np.testing.assert_array_equal(left_band(valid), ~np.maximum.accumulate(valid, axis=1))
    for row, width_ in enumerate(widths):
        measured = np.flatnonzero(valid[row])
        assert width_ == (measured[0] if measured.size else width)
