"""A tree's confidence level needs a minimum sample of hidden measurements; below it the
command states the table's own level, and why."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.command.fill import fill_tree
from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.level import MIN_LEVEL_PIXELS, LevelNotMeasured, tree_level
from depthloop.io.cityscapes import Frame, encode_disparity, frame_path, read_disparity, write_png
from tests.helpers import tiny_confidence_table, write_tiny_tree


def sparse(rng: np.random.Generator, measured: int) -> tuple[np.ndarray, np.ndarray]:
    disparity = np.zeros((32, 48), np.float32)
    valid = np.zeros((32, 48), bool)
    valid.ravel()[rng.choice(valid.size, measured, replace=False)] = True
    disparity[valid] = rng.uniform(4, 20, measured).astype(np.float32)
    return disparity, valid


def test_a_level_from_too_few_pixels_is_refused(tmp_path):
    table = load_confidence_table(tiny_confidence_table(tmp_path / "t.json", hidden_mae_px=1.0))
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)
    frames = [(*sparse(rng, 3), rgb, None)]
    with pytest.raises(LevelNotMeasured, match=f"fewer than the {MIN_LEVEL_PIXELS}"):
        tree_level(table, "background", frames)


def test_the_command_states_the_tables_own_level_with_a_note(tmp_path):
    root = tmp_path / "tree"
    write_tiny_tree(root, {"test": 1})
    path = frame_path(root, "disparity", Frame("test", "city0", 0, 0))
    write_png(path, encode_disparity(*sparse(np.random.default_rng(1), 1)))
    table = tiny_confidence_table(tmp_path / "t.json", expected_px=1.0, hidden_mae_px=1e-3)
    report = fill_tree(
        root,
        tmp_path / "out",
        method="background",
        confidence=tmp_path / "conf",
        confidence_table=table,
    )
    assert "confidence level 1 (as calibrated):" in report.summary
    assert f"fewer than the {MIN_LEVEL_PIXELS} a level is measured on" in report.summary
    confidence = read_disparity(
        frame_path(tmp_path / "conf", "disparity", Frame("test", "city0", 0, 0))
    )
    # the table's 1 px as calibrated: 1 / (1 + 1) at every hole, not a level from one pixel
    holes = read_disparity(path) == 0
    np.testing.assert_allclose(confidence[holes] / 65535, 0.5, atol=1e-4)
