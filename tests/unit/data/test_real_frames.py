"""Real stereo frames from installed packages (``depthloop.data.real_frames``): the pairs, their
ground truth, mirrored pairs and a pair through a Middlebury scene folder."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.data.real_frames import (
    REAL_FRAMES,
    RealPair,
    mirrored,
    right_view_disparity,
    search_range,
    through_scene_folder,
)
from depthloop.io.cityscapes import (
    Camera,
)


def test_right_view_disparity_keeps_the_nearest_surface():
    # a near pixel (d 3) at column 5 and a far one (d 1) at column 3 both land on column 2
    disparity = np.zeros((1, 8), np.float32)
    disparity[0, 5], disparity[0, 3], disparity[0, 7] = 3.0, 1.0, 2.0
    warped = right_view_disparity(disparity)
    assert warped[0].tolist() == [0, 0, 3, 0, 0, 2, 0, 0]


def test_search_range_covers_the_largest_disparity():
    assert search_range(np.array([[0.0, 15.9]])) == 16
    assert search_range(np.array([[16.0]])) == 32
    assert search_range(np.array([[59.9]])) == 64


def test_mirrored_pair_swaps_and_flips_the_views():
    rng = np.random.default_rng(0)
    left, right = (rng.integers(0, 255, (4, 10, 3), dtype=np.uint8) for _ in range(2))
    disparity = np.full((4, 10), 2.0, np.float32)
    pair = mirrored(RealPair(left, right, disparity, Camera(0.2, 100, 100, 3.0, 2.0)))
    assert np.array_equal(pair.left, right[:, ::-1]) and np.array_equal(pair.right, left[:, ::-1])
    # a fronto-parallel plane at 2 px is at 2 px from the other camera too, except the 2
    # columns only that camera sees (mirrored to the left edge), which have no ground truth
    assert np.all(pair.disparity_gt[:, 2:] == 2.0) and np.all(pair.disparity_gt[:, :2] == 0)
    assert pair.camera.u0 == 6.0


def test_motorcycle_ships_with_its_ground_truth():
    pair = REAL_FRAMES["motorcycle"]()
    assert pair.left.shape == pair.right.shape == (500, 741, 3)
    assert 0.9 < pair.gt_valid.mean() < 0.95 and pair.disparity_gt.max() < 64
    assert pair.camera.fx == pytest.approx(994.978)


def test_a_pair_through_a_middlebury_scene_folder_comes_back_exactly():
    rng = np.random.default_rng(0)
    left, right = (rng.integers(0, 255, (6, 9, 3), dtype=np.uint8) for _ in range(2))
    disparity = np.where(rng.random((6, 9)) < 0.3, 0, rng.uniform(1, 40, (6, 9)))
    camera = Camera(0.193001, 994.978, 994.978, 311.193, 254.877)
    pair = RealPair(left, right, disparity.astype(np.float32), camera)
    back = through_scene_folder(pair, 31.086)
    assert np.array_equal(back.left, left) and np.array_equal(back.right, right)
    assert back.disparity_gt.tobytes() == pair.disparity_gt.tobytes()
    assert back.camera == camera  # every number of calib.txt round-trips
