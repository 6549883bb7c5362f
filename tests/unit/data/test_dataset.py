"""What the networks read: inputs, targets and the self-supervised hidden-pixel mask."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.data.dataset import FrameDataset
from depthloop.data.hiding import hide_donor_holes
from depthloop.io.cityscapes import frame_path, read_disparity, read_frame_index


def test_hide_donor_holes_table():
    measured = np.array([[5, 0, 7, 9]], np.uint16)
    donor = np.array([[0, 0, 3, 0]], np.uint16)
    np.testing.assert_array_equal(hide_donor_holes(measured, donor), [[0, 0, 7, 0]])
    with pytest.raises(ValueError):
        hide_donor_holes(measured, donor[:, :2])


def test_completion_items_and_hidden_pixels(prepared_tree):
    prepared, gen0, _ = prepared_tree
    frames = read_frame_index(prepared / "frames.csv", ["train"])
    common = {"model_input": "completion", "target_scale": 32.0, "measured_root": gen0}
    plain = FrameDataset(frames, prepared, target_root=gen0, **common)[0]
    hidden = FrameDataset(frames, prepared, target_root=gen0, hide_offset=1, **common)[0]
    measured = read_disparity(frame_path(gen0, "disparity", frames[0])) > 0
    donor_holes = read_disparity(frame_path(gen0, "disparity", frames[1])) == 0
    assert plain["x"].shape == (2, 16, 32)
    np.testing.assert_array_equal(plain["x"][1].numpy() > 0, measured)  # the mask channel
    np.testing.assert_array_equal(plain["valid"][0].numpy(), measured)
    expected_hidden = measured & donor_holes
    assert expected_hidden.any()
    np.testing.assert_array_equal(hidden["valid"][0].numpy(), expected_hidden)
    np.testing.assert_array_equal(hidden["x"][1].numpy() > 0, measured & ~donor_holes)
    assert (hidden["x"][0].numpy()[expected_hidden] == 0).all()  # the input never sees them
    np.testing.assert_array_equal(hidden["y"], plain["y"])  # the target is the measurement


def test_rgb_items(prepared_tree):
    prepared, gen0, _ = prepared_tree
    frames = read_frame_index(prepared / "frames.csv")
    item = FrameDataset(frames, prepared, model_input="rgb", target_scale=32.0)[2]
    assert item["x"].shape == (3, 16, 32) and "y" not in item
    assert 0.0 <= float(item["x"].min()) and float(item["x"].max()) <= 1.0
