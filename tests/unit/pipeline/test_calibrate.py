"""calibrate_confidence on a tiny tree with ground truth, and the fills that read its table."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

from depthloop.command.fill import fill_tree
from depthloop.errors import DepthloopError
from depthloop.fill.confidence import TABLE_VERSION, scale_from_confidence
from depthloop.fill.filler import CLASSICAL_FILLS, classical_filler, classical_parts
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
    encode_disparity,
    frame_path,
    read_disparity,
    read_rgb,
    write_frame_index,
    write_png,
)
from depthloop.pipeline.calibrate import calibrate_confidence
from stages import calibrate_confidence as calibrate_stage
from tests.helpers import ROOT

WIDTH, HEIGHT, SHIFT_PX = 64, 32, 6
DISTANCE_EDGES, GAP_EDGES, SPREAD_EDGES = [1.5, 4.5], [1.0, 4.0], [1.0, 4.0]


def write_tree(root, split: str = "val", frames: int = 2) -> list[Frame]:
    """A textured plane at SHIFT_PX with a near box, a left band and a hole per frame."""
    written = []
    for index in range(frames):
        rng = np.random.default_rng(index)
        texture = rng.integers(0, 256, (HEIGHT, WIDTH + SHIFT_PX, 3), dtype=np.uint8)
        truth = np.full((HEIGHT, WIDTH), float(SHIFT_PX), np.float32)
        truth[8:20, 30:44] = 12.0  # a nearer box: a jump for the fills to get wrong
        valid = np.ones((HEIGHT, WIDTH), bool)
        valid[:, :16] = False
        valid[4 + index : 24, 24:34] = False
        frame = Frame(split, "tinytown", 0, index)
        write_png(frame_path(root, "leftImg8bit", frame), texture[:, :-SHIFT_PX])
        write_png(frame_path(root, "rightImg8bit", frame), texture[:, SHIFT_PX:])
        write_png(frame_path(root, "disparity", frame), encode_disparity(truth, valid))
        write_png(frame_path(root, "disparity_gt", frame), encode_disparity(truth))
        written.append(frame)
    write_frame_index(root / "frames.csv", written)
    return written


def test_the_table_states_each_fills_mae_on_its_calibration_pixels(tmp_path):
    frames = write_tree(tmp_path / "tree")
    table, summary = calibrate_confidence(
        tmp_path / "tree", "val", DISTANCE_EDGES, GAP_EDGES, SPREAD_EDGES, 1
    )
    assert set(table.fills) == set(CLASSICAL_FILLS) and summary["frames"] == 2
    assert summary["stereo_background"]["remeasured_pixels"] > 0
    for name in ("nearest", "background", "stereo_background"):
        errors, expected = [], []
        for frame in frames:
            codes = read_disparity(frame_path(tmp_path / "tree", "disparity", frame))
            truth = decode_disparity(
                read_disparity(frame_path(tmp_path / "tree", "disparity_gt", frame))
            )[0]
            rgb = read_rgb(frame_path(tmp_path / "tree", "leftImg8bit", frame))
            right = read_rgb(frame_path(tmp_path / "tree", "rightImg8bit", frame))
            filled = classical_filler(name, table).fill(codes, rgb, right)
            holes = codes == 0
            errors.append(np.abs(decode_disparity(filled.disparity)[0] - truth)[holes])
            expected.append(scale_from_confidence(filled.confidence)[holes])
        # each bin's value is its pixels' mean error: the mean over them all is their MAE
        error, bound = np.concatenate(errors), np.concatenate(expected)
        assert bound.mean() == pytest.approx(error.mean(), rel=1e-3), name
        assert error.mean() > 0.01, name  # the box makes every fill err somewhere


def test_calibrate_refuses_an_empty_split_and_frames_without_ground_truth(tmp_path):
    frames = write_tree(tmp_path / "tree")
    with pytest.raises(DepthloopError, match="lists no test frame"):
        calibrate_confidence(tmp_path / "tree", "test", DISTANCE_EDGES, GAP_EDGES, SPREAD_EDGES, 1)
    with pytest.raises(DepthloopError, match="bin edges must rise"):
        calibrate_confidence(tmp_path / "tree", "val", [4.0, 2.0], GAP_EDGES, SPREAD_EDGES, 1)
    frame_path(tmp_path / "tree", "disparity_gt", frames[1]).unlink()
    with pytest.raises(DepthloopError, match="need their ground truth"):
        calibrate_confidence(tmp_path / "tree", "val", DISTANCE_EDGES, GAP_EDGES, SPREAD_EDGES, 1)


def test_stage_writes_the_table_that_fill_tree_reads(tmp_path, monkeypatch):
    write_tree(tmp_path / "randomised")
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    argv = ["calibrate_confidence", "--frames", "randomised"]
    argv += ["--table", "models/confidence.json", "--metrics", "metrics/calibrate.json"]
    monkeypatch.setattr(sys, "argv", argv)
    calibrate_stage.main()
    written = json.loads((tmp_path / "models/confidence.json").read_text())
    summary = json.loads((tmp_path / "metrics/calibrate.json").read_text())
    assert written["version"] == TABLE_VERSION and summary["frames"] == 2
    for name, entry in written["fills"].items():  # the reference of a tree's level
        assert entry["hidden_mae"] == summary[name]["hidden_mae_px"] >= 0, name
    assert summary["stereo_background"]["hidden_pixels"] > 0
    # the default fill of a tree with right views, with the table where the pipeline writes it
    tree = tmp_path / "user"
    frames = write_tree(tree, split="test")
    report = fill_tree(tree, tmp_path / "filled", confidence=tmp_path / "conf")
    assert report.method == "stereo_background"
    # on these planes it fills every hidden measurement exactly: no level to measure against
    assert "confidence level 1 (as calibrated): " in report.summary
    assert "no hidden-measurement MAE of the stereo_background fill" in report.summary
    # the same frames as the calibration's, hidden the same way: the tree is at level 1
    again = fill_tree(tree, tmp_path / "bg", method="background", confidence=tmp_path / "bgc")
    assert "; confidence level 1: the background fill errs 1.48 px at" in again.summary
    for frame in frames:
        measured = read_disparity(frame_path(tree, "disparity", frame))
        confidence = read_disparity(frame_path(tmp_path / "conf", "disparity", frame))
        assert confidence.shape == measured.shape
        assert np.all(confidence[measured > 0] == 65535) and np.all(
            confidence[measured == 0] < 65535
        )
    # the table is an input: a classical fill's confidence without one is named
    (tmp_path / "models/confidence.json").unlink()
    with pytest.raises(DepthloopError, match="expected-error table calibrate_confidence"):
        fill_tree(tree, tmp_path / "again", method="nearest", confidence=tmp_path / "conf2")
    assert not (tmp_path / "again").exists()


def test_stereo_parts_need_both_views():
    disparity = np.ones((4, 8), np.float32)
    with pytest.raises(AssertionError, match="reads both views"):
        classical_parts("stereo_background", disparity, disparity > 0, None, None)
