"""Another surface nearby, told by the right view: a farther one seen through a gap in a nearer
object, and a nearer thin one the matcher lost."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.command.fillers import load_filler
from depthloop.fill.candidates import CANDIDATES, candidate_fills
from depthloop.fill.classical import fill_background
from depthloop.fill.filler import classical_filler
from depthloop.fill.stereo import (
    FARTHER_RADIUS_PX,
    complete_stereo_background,
    deepest_nearby,
    fill_stereo_background,
    nearby_surface_at_holes,
    nearest_nearby,
    photometric_cost,
)
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.learned.guided import fixed_at_holes
from depthloop.stereo.holes import OTHER, kinds_per_hole
from tests.helpers import tiny_guided_checkpoint

WIDTH, HEIGHT = 96, 48
FAR_PX, NEAR_PX = 4.0, 10.0  # a textured far plane, and a nearer textured board in front of it
BOARD_ROWS, BOARD_COLUMNS = slice(12, 36), slice(30, 70)
GAP_ROWS, GAP_COLUMNS = slice(16, 32), slice(44, 56)  # a window in the board: the far plane
# the right view sees the far plane through the window where the window, moved by the board's
# disparity, still covers it (its first 12 - (10 - 4) columns); these pixels' 3x3 patches lie
# in that part
SEEN = slice(GAP_COLUMNS.start + 1, GAP_COLUMNS.stop - int(NEAR_PX - FAR_PX) - 1)
SEEN_ROWS = slice(GAP_ROWS.start + 1, GAP_ROWS.stop - 1)
PATCH_ON_BOARD = (slice(20, 28), slice(33, 39))  # a hole on the board itself


def render(offset: float, texture_far: np.ndarray, texture_near: np.ndarray) -> np.ndarray:
    """The view from a camera ``offset`` disparities to the right (0: the left view)."""
    image = np.empty((HEIGHT, WIDTH, 3), np.uint8)
    columns = np.arange(WIDTH)
    for row in range(HEIGHT):  # a reference renderer: one row of the scene at a time
        far = np.clip(columns + int(FAR_PX * offset), 0, WIDTH + 15)
        image[row] = texture_far[row, far]
        if BOARD_ROWS.start <= row < BOARD_ROWS.stop:
            source = columns + int(NEAR_PX * offset)  # the left-view column seen here
            on_board = (source >= BOARD_COLUMNS.start) & (source < BOARD_COLUMNS.stop)
            if GAP_ROWS.start <= row < GAP_ROWS.stop:
                on_board &= (source < GAP_COLUMNS.start) | (source >= GAP_COLUMNS.stop)
            image[row, on_board] = texture_near[row, source[on_board]]
    return image


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, measured disparity, valid, true disparity): the board and the far plane
    measured exactly everywhere but the window and a patch on the board (holes)."""
    rng = np.random.default_rng(0)
    texture_far = rng.integers(0, 256, (HEIGHT, WIDTH + 16, 3), dtype=np.uint8)
    texture_near = rng.integers(0, 256, (HEIGHT, WIDTH + 16, 3), dtype=np.uint8)
    left, right = render(0, texture_far, texture_near), render(1, texture_far, texture_near)
    truth = np.full((HEIGHT, WIDTH), FAR_PX, np.float32)
    truth[BOARD_ROWS, BOARD_COLUMNS] = NEAR_PX
    truth[GAP_ROWS, GAP_COLUMNS] = FAR_PX
    valid = np.ones((HEIGHT, WIDTH), bool)
    valid[GAP_ROWS, GAP_COLUMNS] = False
    valid[PATCH_ON_BOARD] = False
    return left, right, np.where(valid, truth, 0).astype(np.float32), valid, truth


def pole_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, measured disparity, valid): a 3 px wide pole at NEAR_PX + 2 px in front of
    the far plane, lost by the matcher over 5 rows (with some of the plane either side)."""
    near = NEAR_PX + 2
    pole = slice(50, 53)
    rng = np.random.default_rng(1)
    texture_far = rng.integers(0, 256, (HEIGHT, WIDTH + 16, 3), dtype=np.uint8)
    texture_pole = rng.integers(0, 256, (HEIGHT, WIDTH + 16, 3), dtype=np.uint8)
    columns = np.arange(WIDTH)
    left = texture_far[:, :WIDTH].copy()
    left[:, pole] = texture_pole[:, pole]
    right = texture_far[:, columns + int(FAR_PX)].copy()
    on_pole = (columns + int(near) >= pole.start) & (columns + int(near) < pole.stop)
    right[:, on_pole] = texture_pole[:, columns[on_pole] + int(near)]
    truth = np.full((HEIGHT, WIDTH), FAR_PX, np.float32)
    truth[:, pole] = near
    valid = np.ones((HEIGHT, WIDTH), bool)
    valid[20:25, 47:56] = False
    return left, right, np.where(valid, truth, 0).astype(np.float32), valid


def test_a_thin_nearer_surface_the_matcher_lost_is_taken_from_nearby():
    left, right, disparity, valid = pole_scene()
    assert (fill_background(disparity, valid)[20:25, 47:56] == FAR_PX).all()
    filled = fill_stereo_background(disparity, valid, left, right)
    np.testing.assert_array_equal(filled[20:25, 51], NEAR_PX + 2)  # the pole's middle column
    np.testing.assert_array_equal(filled[20:25, 47:49], FAR_PX)  # the plane left of it
    np.testing.assert_array_equal(filled[valid], disparity[valid])
    nearest = nearest_nearby(disparity, valid, 3)  # 3 rows up or down reach the measured pole
    assert nearest[22, 51] == NEAR_PX + 2 and nearest[22, 45] == FAR_PX  # 45: 5 px from it
    assert np.isneginf(nearest_nearby(disparity, np.zeros_like(valid), 2)).all()


def test_the_deepest_measurement_nearby_is_the_window_s_smallest():
    disparity = np.full((9, 9), 7.0, np.float32)
    disparity[0, 0] = 2.0
    valid = np.ones((9, 9), bool)
    valid[4, 4] = False
    disparity[4, 4] = 0.0  # a hole's value is never taken
    deepest = deepest_nearby(disparity, valid, 2)
    assert deepest[2, 2] == 2.0 and deepest[3, 3] == 7.0 and deepest[4, 4] == 7.0
    assert np.isinf(deepest_nearby(disparity, np.zeros_like(valid), 2)).all()  # none measured


def test_the_true_disparity_matches_the_right_view_best(scene):
    left, right, _, _, truth = scene
    rows, columns = np.mgrid[SEEN_ROWS, SEEN]
    pixels = (rows * WIDTH + columns).ravel()
    at_truth = photometric_cost(left, right, pixels, np.full(pixels.size, FAR_PX, np.float32))
    at_board = photometric_cost(left, right, pixels, np.full(pixels.size, NEAR_PX, np.float32))
    assert (at_truth == 0).all() and (at_board > 0).all()
    outside = photometric_cost(left, right, np.array([0]), np.array([5.0], np.float32))
    assert outside[0] > 0  # the match of column 0 at 5 px falls outside the right image


def test_the_window_takes_the_far_plane_and_the_board_keeps_its_surface(scene):
    left, right, disparity, valid, truth = scene
    background = fill_background(disparity, valid)
    assert (background[GAP_ROWS, GAP_COLUMNS] == NEAR_PX).all()  # both row neighbours: the board
    filled = fill_stereo_background(disparity, valid, left, right)
    np.testing.assert_array_equal(filled[valid], disparity[valid])
    np.testing.assert_array_equal(filled[SEEN_ROWS, SEEN], FAR_PX)  # seen through the window
    np.testing.assert_array_equal(filled[PATCH_ON_BOARD], NEAR_PX)  # the board itself
    # where the right view does not see through the window, each value is one of the two
    assert np.isin(filled[GAP_ROWS, GAP_COLUMNS], [FAR_PX, NEAR_PX]).all()
    error = np.abs(filled - truth)[~valid].mean()
    assert error < 0.5 * np.abs(background - truth)[~valid].mean()


def test_only_holes_of_the_other_kinds_farther_than_the_fill_are_asked(scene):
    left, right, disparity, valid, _ = scene
    holes = np.flatnonzero(~valid)
    assert (kinds_per_hole(disparity, valid, left) == OTHER).all()
    background = fill_background(disparity, valid).ravel()[holes]
    through = nearby_surface_at_holes(disparity, valid, holes, background, left, right)
    assert through.shape == holes.shape and through.dtype == np.float32
    assert (through[~np.isnan(through)] == FAR_PX).all()
    # a fill at the far plane has nothing farther within the window, and the board in front of
    # it matches nowhere in the window (the right view sees the plane there)
    at_far = np.full(holes.size, FAR_PX, np.float32)
    window = np.isin(holes, (np.mgrid[SEEN_ROWS, SEEN][0] * WIDTH + np.mgrid[SEEN_ROWS, SEEN][1]))
    kept = nearby_surface_at_holes(disparity, valid, holes, at_far, left, right)
    assert np.isnan(kept[window]).all()
    # textureless holes (a flat grey left view) are not asked
    grey = np.full_like(left, 128)
    assert np.isnan(nearby_surface_at_holes(disparity, valid, holes, background, grey, grey)).all()
    # nor is a hole with no measurement within the radius
    lone = np.zeros((HEIGHT, WIDTH), bool)
    lone[0, 0] = True
    lone_holes = np.flatnonzero(~lone)
    far = lone_holes > FARTHER_RADIUS_PX * (WIDTH + 1)  # past the radius of (0, 0)
    through = nearby_surface_at_holes(
        np.where(lone, 1.0, 0).astype(np.float32), lone, lone_holes,
        np.full(lone_holes.size, 50.0, np.float32), left, right,
    )  # fmt: skip
    assert np.isnan(through[far]).all()


def test_the_classical_filler_gives_the_stereo_fill(scene):
    left, right, disparity, valid, _ = scene
    codes = encode_disparity(disparity, valid)
    filler = classical_filler("stereo_background")
    expected = encode_disparity(fill_stereo_background(disparity, valid, left, right))
    np.testing.assert_array_equal(filler.fill(codes, left, right).disparity, expected)
    completed, seen = complete_stereo_background(disparity, valid, left, right)
    np.testing.assert_array_equal(encode_disparity(completed), expected)
    assert seen[SEEN_ROWS, SEEN].all() and not (seen & valid).any()
    assert not seen[PATCH_ON_BOARD].any()


def test_the_guided_fill_fixes_the_nearby_surface_holes_to_the_default_s_value(scene, tmp_path):
    left, right, disparity, valid, _ = scene
    holes = np.flatnonzero(~valid)
    candidates, _ = candidate_fills(disparity, valid)
    at_holes = candidates.reshape(len(CANDIDATES), -1)[:, holes]
    fixed = fixed_at_holes(disparity, valid, holes, at_holes, left, right)
    default = fill_stereo_background(disparity, valid, left, right).ravel()[holes]
    taken = ~np.isnan(fixed)
    assert taken.sum() >= (SEEN.stop - SEEN.start) * (SEEN_ROWS.stop - SEEN_ROWS.start)
    np.testing.assert_array_equal(fixed[taken], default[taken])
    assert np.isnan(fixed_at_holes(disparity, valid, holes, at_holes)).all()  # no right view
    filler = load_filler(tiny_guided_checkpoint(tmp_path / "guided.pt"), device="cpu")
    codes = encode_disparity(disparity, valid)
    filled, _ = decode_disparity(filler.fill(codes, left, right).disparity)
    np.testing.assert_allclose(filled.ravel()[holes[taken]], default[taken], atol=1 / 256)
