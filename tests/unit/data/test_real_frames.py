"""Real stereo frames (a test set), the region split of the hole error, and calibration."""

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
from depthloop.errors import DepthloopError
from depthloop.evaluation.metrics import calibration
from depthloop.fill.classical import fill_background, fill_row_interpolation
from depthloop.io.cityscapes import (
    Camera,
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.pipeline.real_frames import write_real_tree
from depthloop.stereo.holes import left_band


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


def test_real_tree_is_a_measured_cityscapes_test_tree(tmp_path):
    summary = write_real_tree(tmp_path / "real", ["motorcycle"], block_size=5)
    (frame,) = read_frame_index(tmp_path / "real" / "frames.csv")
    assert frame.split == "test" and summary["middlebury"]["motorcycle"]["max_disparity"] == 64
    measured, valid = decode_disparity(
        read_disparity(frame_path(tmp_path / "real", "disparity", frame))
    )
    gt, gt_valid = decode_disparity(
        read_disparity(frame_path(tmp_path / "real", "disparity_gt", frame))
    )
    assert read_rgb(frame_path(tmp_path / "real", "leftImg8bit", frame)).shape == (500, 741, 3)
    # real matcher holes, the left band among them; the measured pixels match the truth closely
    assert 0.1 < (~valid).mean() < 0.3 and left_band(valid)[:, :60].mean() > 0.9
    both = valid & gt_valid
    assert np.median(np.abs(measured[both] - gt[both])) < 0.5


def test_calibration_table():
    errors = np.array([1.0, 2.0, 3.0, 4.0])
    scores = calibration(errors, np.array([0.5, 1.0, 1.5, 2.0]))
    assert scores["expected_error_px"] == pytest.approx(1.25)
    assert scores["expected_over_mae"] == pytest.approx(0.5)
    assert scores["spearman_b_error"] == pytest.approx(1.0)


def test_column_background_and_row_interpolation_tables():
    disparity = np.array([[4, 0, 0, 0, 8], [0, 0, 0, 0, 0], [2, 0, 0, 0, 6]], np.float32)
    valid = disparity > 0
    interpolated = fill_row_interpolation(disparity, valid)
    np.testing.assert_allclose(interpolated[0], [4, 5, 6, 7, 8])
    np.testing.assert_allclose(interpolated[2], [2, 3, 4, 5, 6])
    columns = fill_background(disparity, valid, axis=0)
    np.testing.assert_array_equal(columns[:, 0], [4, 2, 2])  # the farther of up and down
    np.testing.assert_array_equal(columns[:, 4], [8, 6, 6])


@pytest.mark.parametrize("names", [["motorcycle", "motorcycle"], ["kitti"]])
def test_unknown_or_repeated_real_frames_are_refused(tmp_path, names):
    with pytest.raises(DepthloopError, match="real.frames"):
        write_real_tree(tmp_path / "real", names, block_size=5)
    assert not (tmp_path / "real").exists()


@pytest.mark.parametrize("matchers", [["sgbm", "sgbm"], ["census"], []])
def test_unknown_repeated_or_no_matchers_are_refused(tmp_path, matchers):
    with pytest.raises(DepthloopError, match="real.matchers"):
        write_real_tree(tmp_path / "real", ["motorcycle"], block_size=5, matchers=matchers)
    assert not (tmp_path / "real").exists()


def test_every_matcher_writes_each_frame_as_a_city_of_its_own_matcher_by_matcher(tmp_path):
    names, matchers = ["motorcycle", "motorcycle_mirrored"], ["sgbm", "bm15", "sgbm_hh9"]
    summary = write_real_tree(tmp_path / "real", names, block_size=5, matchers=matchers)
    frames = read_frame_index(tmp_path / "real" / "frames.csv")
    cities = ["middlebury", "middlebury_bm15", "middlebury_sgbm_hh9"]
    # matcher by matcher, so the donor of the hidden protocol (the next frame) is another pair
    assert [frame.city for frame in frames] == [city for city in cities for _ in names]
    assert [frame.seq for frame in frames] == [0, 1] * 3
    assert list(summary) == cities and list(summary["middlebury_bm15"]) == names
    maps = [
        decode_disparity(read_disparity(frame_path(tmp_path / "real", "disparity", frame)))[1]
        for frame in frames[::2]
    ]
    gt = decode_disparity(read_disparity(frame_path(tmp_path / "real", "disparity_gt", frames[0])))[
        0
    ]
    for frame in frames[::2]:  # the same pair and ground truth under every matcher
        truth = read_disparity(frame_path(tmp_path / "real", "disparity_gt", frame))
        assert np.array_equal(decode_disparity(truth)[0], gt)
    # other holes: each matcher misses pixels the others measure, all of them the left band
    for first, second in [(0, 1), (0, 2), (1, 2)]:
        assert (maps[first] & ~maps[second]).mean() > 0.01
    for valid, row in zip(maps, (summary[city]["motorcycle"] for city in cities), strict=True):
        assert left_band(valid)[:, :60].mean() > 0.9
        assert 10 < row["hole_pct"] < 35 and row["matcher_mae_px"] < 1.5
