"""Hiding measured pixels like the frame's own holes, and the crops adapt trains on."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from depthloop.data.hiding import (
    MAX_HIDDEN_OF_MEASURED,
    hide_like_kinds,
    new_band,
    would_be_occluded,
)
from depthloop.learned.dataset import cropped
from depthloop.stereo.holes import left_band


def test_occlusion_like_sits_on_the_far_side_as_wide_as_the_jump():
    disparity = np.array([[4, 4, 4, 4, 4, 4, 4, 7, 7, 7]], np.float32)  # +3 px from 6 to 7
    mask = would_be_occluded(disparity, np.ones_like(disparity, bool))
    assert mask[0].tolist() == [False] * 4 + [True] * 3 + [False] * 3


def test_occlusion_like_ignores_steps_towards_the_far_side():
    disparity = np.array([[7, 7, 7, 7, 4, 4, 4, 4]], np.float32)
    assert not would_be_occluded(disparity, np.ones_like(disparity, bool)).any()


def test_new_band_starts_at_each_rows_first_measurement():
    valid = np.array([[0, 0, 1, 1, 1, 1], [0, 1, 1, 1, 1, 1]], bool)
    band = new_band(valid, 2)
    assert band.tolist() == [[0, 0, 1, 1, 0, 0], [0, 1, 1, 0, 0, 0]]
    assert left_band(valid & ~band)[band].all()  # nothing measured left of it once hidden


@pytest.fixture
def street():
    """A 60x90 map: a near box in front of a slanted far plane, some holes of each kind."""
    rng = np.random.default_rng(3)
    ys, xs = np.mgrid[0:60, 0:90].astype(np.float32)
    disparity = 4 + 0.05 * ys
    disparity[20:40, 50:70] = 14.0  # a near box: a 10 px jump at its left edge
    valid = np.ones((60, 90), bool)
    valid[:, :8] = False  # the band
    valid[20:40, 40:50] = False  # its occlusion
    valid[rng.random(valid.shape) < 0.05] = False
    rgb = rng.integers(0, 255, (60, 90, 3), dtype=np.uint8)
    rgb[45:, :] = 128  # a plain floor
    return disparity.astype(np.float32), valid, rgb


def test_hide_like_kinds_hides_measured_pixels_only_and_within_budget(street):
    disparity, valid, rgb = street
    hidden = hide_like_kinds(disparity, valid, rgb, np.random.default_rng(0))
    assert hidden.dtype == bool and hidden.shape == valid.shape
    assert not (hidden & ~valid).any()
    assert 0 < hidden.sum() <= 1.2 * MAX_HIDDEN_OF_MEASURED * valid.sum()
    assert left_band(valid & ~hidden).sum() > left_band(valid).sum()  # a fresh band


def test_hide_like_kinds_is_repeatable_and_leaves_its_inputs(street):
    disparity, valid, rgb = street
    before = [a.copy() for a in street]
    first = hide_like_kinds(disparity, valid, rgb, np.random.default_rng(5))
    second = hide_like_kinds(disparity, valid, rgb, np.random.default_rng(5))
    assert (first == second).all()
    assert all((a == b).all() for a, b in zip(before, street, strict=True))


def test_cropped_cuts_images_pads_small_frames_and_keeps_the_unit():
    item = {
        "x": torch.arange(2 * 4 * 6, dtype=torch.float32).reshape(2, 4, 6),
        "valid": torch.ones(1, 4, 6, dtype=torch.bool),
        "scale": torch.tensor([[[3.0]]]),
        "index": 1,
    }
    out = cropped(item, (4, 8), np.random.default_rng(0))
    assert out["x"].shape == (2, 8, 4) and out["valid"].shape == (1, 8, 4)
    assert not out["valid"][:, 4:].any()  # the padding is never supervised
    assert out["scale"].item() == 3.0 and out["index"] == 1
    left = int(torch.nonzero(item["x"][0, 0] == out["x"][0, 0, 0])[0])
    assert (out["x"][:, :4] == item["x"][:, :, left : left + 4]).all()
