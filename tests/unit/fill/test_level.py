"""A tree's level against the confidence table: the fill's MAE at the tree's own measurements
hidden like its holes, over the table's at its calibration frames'."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.data.hiding import hide_like_kinds
from depthloop.errors import DepthloopError
from depthloop.fill.classical import fill_background
from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.level import (
    LEVEL_FRAMES,
    hidden_error,
    hidden_mae,
    level_rng,
    sampled,
    tree_level,
)
from tests.helpers import tiny_confidence_table


def frame(seed: int, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
    """A 48x96 map of ``steps`` vertical bands of random disparity (more steps: more jumps for
    a fill to get wrong), a left band and a few holes, and its left view."""
    rng = np.random.default_rng(seed)
    bands = rng.uniform(4, 30, steps).astype(np.float32)
    disparity = np.repeat(bands, -(-96 // steps))[:96][None].repeat(48, 0)
    valid = np.ones((48, 96), bool)
    valid[:, :8] = False
    valid[rng.random((48, 96)) < 0.1] = False
    rgb = rng.integers(0, 256, (48, 96, 3), dtype=np.uint8)
    return np.where(valid, disparity, 0).astype(np.float32), valid, rgb, None


def test_the_hidden_error_is_the_fills_error_at_the_hidden_measurements():
    disparity, valid, rgb, _ = frame(0, 6)
    error, pixels = hidden_error("background", disparity, valid, rgb, None, level_rng(0))
    hidden = hide_like_kinds(disparity, valid, rgb, level_rng(0))
    kept = valid & ~hidden
    filled = fill_background(np.where(kept, disparity, 0).astype(np.float32), kept)
    assert pixels == hidden.sum() > 0
    assert error == pytest.approx(float(np.abs(filled - disparity)[hidden].sum()), rel=1e-6)


def test_the_level_is_the_trees_hidden_mae_over_the_tables(tmp_path):
    frames = [frame(seed, 6) for seed in range(3)]
    mae, pixels, count = hidden_mae("background", frames)
    assert count == 3 and pixels > 0 and mae > 0
    table = load_confidence_table(tiny_confidence_table(tmp_path / "t", hidden_mae_px=2 * mae))
    level = tree_level(table, "background", frames)
    assert level is not None and level.level == pytest.approx(0.5)
    assert (level.hidden_mae, level.pixels, level.frames) == (mae, pixels, 3)
    line = level.describe("background")
    assert "confidence level 0.5: the background fill errs" in line
    assert f"{2 * mae:.3g} px at the table's calibration frames" in line
    # a tree with more depth steps is harder for the fill: its level is higher
    harder = tree_level(table, "background", [frame(seed, 24) for seed in range(3)])
    assert harder is not None and harder.level > level.level
    # without the table's reference there is nothing to measure against
    plain = load_confidence_table(tiny_confidence_table(tmp_path / "p"))
    assert tree_level(plain, "background", frames) is None
    empty = [(np.zeros((48, 96), np.float32), np.zeros((48, 96), bool), frames[0][2], None)]
    with pytest.raises(DepthloopError, match="0 measured pixel.s. to hide in 1 frame"):
        tree_level(table, "background", empty)


def test_a_level_is_measured_on_frames_spread_through_the_tree():
    assert sampled(5) == [0, 1, 2, 3, 4]
    chosen = sampled(1000)
    assert len(chosen) == LEVEL_FRAMES and chosen[0] == 0 and chosen[-1] == 999
    assert np.all(np.diff(chosen) >= 60)
