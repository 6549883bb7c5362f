"""The real_frames stage (``depthloop.pipeline.real_frames``): the real pairs written as a
measured Cityscapes test tree, one city per matcher, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import (
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.pipeline.real_frames import write_real_tree
from depthloop.stereo.holes import left_band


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
