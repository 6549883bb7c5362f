"""The matchers of ``depthloop.stereo.matcher`` on a textured plane shifted by a known disparity."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.stereo.matcher import (
    BM_BLOCK_SIZE,
    MATCHERS,
    measure_block_matching,
    measure_disparity,
    measure_sgbm_8path,
)

SHIFT_PX = 7  # the plane's disparity
SEARCH_PX = 32


@pytest.fixture(scope="module")
def pair() -> tuple[np.ndarray, np.ndarray]:
    """A random-texture fronto-parallel plane: the right view is the left shifted left."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (48, 96 + SHIFT_PX), dtype=np.uint8)
    texture = np.repeat(texture[..., None], 3, axis=2)
    return np.ascontiguousarray(texture[:, :-SHIFT_PX]), np.ascontiguousarray(texture[:, SHIFT_PX:])


@pytest.mark.parametrize("name", list(MATCHERS))
def test_every_matcher_finds_the_plane_and_leaves_the_left_band(pair, name):
    disparity, valid = MATCHERS[name](*pair, SEARCH_PX, 5)
    assert disparity.dtype == np.float32 and valid.dtype == np.bool_
    assert np.all(disparity[~valid] == 0)
    # the plane, where measured; and nothing in the first columns, below the search range
    assert np.median(np.abs(disparity[valid] - SHIFT_PX)) < 0.25 and valid.mean() > 0.3
    assert not valid[:, : SEARCH_PX // 2].any()


def test_block_matching_misses_a_flat_surface_and_uses_its_own_window(pair):
    left, right = (view.copy() for view in pair)
    left[:, 60:], right[:, 60 - SHIFT_PX :] = 128, 128  # a textureless right part
    _, valid = measure_block_matching(left, right, SEARCH_PX)
    assert not valid[:, 60 + BM_BLOCK_SIZE :].any()
    # the 8-path SGBM and the project SGBM hold other holes on the same pair
    sgbm = measure_disparity(left, right, SEARCH_PX, 5)[1]
    eight_path = measure_sgbm_8path(left, right, SEARCH_PX)[1]
    assert (sgbm != eight_path).any() and (sgbm != valid).any()


@pytest.mark.parametrize("search, window", [(30, 9), (32, 8)])
def test_bad_search_ranges_and_windows_are_refused(pair, search, window):
    for match in (measure_block_matching, measure_sgbm_8path):
        with pytest.raises(ValueError, match="max_disparity|block_size"):
            match(*pair, search, window)


def test_measure_rejects_bad_search_range():
    image = np.zeros((48, 96, 3), np.uint8)
    with pytest.raises(ValueError, match="multiple of 16"):
        measure_disparity(image, image, 40, 5)
