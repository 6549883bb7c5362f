"""Maps that leave little to fill from: a map with no measured pixel (alone: refused, naming the
file; in a tree: the other frames written and the one named), maps too small for the stereo
matcher, a one-pixel-wide frame in a tree, a band whose stereo matches contradict every
measurement (the background fill instead): each filled or named in one line, never a traceback,
the user's folder otherwise unchanged.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from depthloop.io.cityscapes import Frame, frame_path, read_disparity, write_png
from tests.helpers import (
    ForkedRun,
    forkserver,
    guided,
    one_disparity,
    refuse_case,
    snapshot,
    tree,
    without,
    write_tiny_tree,
)

CASE_TIMEOUT_S = 90  # the guided filler's cases: more than the default
FORKSERVER = forkserver(["depthloop.cli", "tests.helpers"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ------------------------------------------------------------------------ no measured pixel


def test_single_map_with_no_measured_pixel_names_the_file(work, tmp_path):
    empty = work / "empty.png"
    write_png(empty, np.zeros((16, 32), np.uint16))
    argv = ["fill", empty, work / "out.png", "--method", "nearest"]
    refuse_case(work, tmp_path, argv, empty, "has no measured pixel")


def test_tree_fills_every_other_frame_and_names_one_with_no_measured_pixel(work, tmp_path):
    empty = one_disparity(work)
    write_png(empty, np.zeros_like(read_disparity(empty)))
    out = work / "out"
    result = Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path)
    assert result.wait() == 1, result.output
    line = result.last_line
    assert line.startswith(f"depthloop: error: {empty}: has no measured pixel"), line
    assert f"the other 3 frame(s) were written to {out}" in line
    written = sorted(p.name for p in out.rglob("*_disparity.png"))
    assert len(written) == 3 and empty.name not in written


# -------------------------------------------------------- the band; maps too small to match


def twenty_px_pair(work: Path) -> tuple[Path, Path, Path]:
    """A 20 px wide map whose every measurement is 60 px, with a 12 px band, and a pair whose
    texture matches at 7 px there: SGBM's band match contradicts every measurement."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (24, 27, 3), dtype=np.uint8)
    codes = np.zeros((24, 20), np.uint16)
    codes[:, 12:] = 60 * 256 + 1  # Cityscapes: d = (p - 1) / 256
    paths = work / "narrow.png", work / "narrow_left.png", work / "narrow_right.png"
    for path, image in zip(paths, (codes, texture[:, :20], texture[:, 7:]), strict=True):
        write_png(path, np.ascontiguousarray(image))
    return paths


def test_band_matches_that_contradict_the_map_fall_back_to_the_background_fill(work, tmp_path):
    disparity, left, right = twenty_px_pair(work)
    out = work / "filled.png"
    before = snapshot(work)
    argv = ["fill", disparity, out, "--rgb", left, "--right", right]
    result = Run(argv, work, tmp_path)
    assert result.wait() == 0, result.output
    assert "stereo_background" in result.last_line
    filled = (read_disparity(out).astype(np.float32) - 1) / 256
    np.testing.assert_array_equal(filled, 60.0)  # the band too: the map's own 60 px
    assert without(snapshot(work), "filled.png") == before


def tiny_map(work: Path, height: int, width: int) -> list:
    """A map ``height`` x ``width`` with measurements on every other row, and its views."""
    rng = np.random.default_rng(1)
    codes = np.zeros((height, width), np.uint16)
    codes[::2, -1] = 3 * 256 + 1
    view = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    paths = [work / f"tiny_{name}.png" for name in ("map", "left", "right")]
    images: list[np.ndarray] = [codes, view, view]
    for path, image in zip(paths, images, strict=True):
        write_png(path, image)
    return [paths[0], "--rgb", paths[1], "--right", paths[2]]


@pytest.mark.parametrize("size", [(200, 1), (200, 2), (1, 200), (4, 40)])
@pytest.mark.parametrize("method", ["default", "guided"])
def test_maps_too_small_for_the_matcher_are_filled(work, tmp_path, size, method):
    source = tiny_map(work, *size)
    out = work / "filled.png"
    options = [] if method == "default" else guided(work)
    before = snapshot(work)
    result = Run(["fill", *source, out, *options], work, tmp_path)
    assert result.wait() == 0, result.output
    assert "Traceback" not in result.output
    filled = read_disparity(out)
    assert filled.shape == size and (filled > 0).all()
    assert without(snapshot(work), "filled.png") == before


def test_a_tree_with_a_one_pixel_wide_frame_is_filled(work, tmp_path):
    root = work / "stereo"
    write_tiny_tree(root, {"test": 2})  # with right views: the default reads them
    narrow = Frame("test", "city0", 0, 9)
    codes = np.zeros((200, 1), np.uint16)
    codes[::2] = 3 * 256 + 1
    view = np.random.default_rng(2).integers(0, 256, (200, 1, 3), dtype=np.uint8)
    for kind, image in (("disparity", codes), ("leftImg8bit", view), ("rightImg8bit", view)):
        write_png(frame_path(root, kind, narrow), image)
    for options in ([], guided(work)):
        out = work / f"out{len(options)}"
        result = Run(["fill", root, out, *options], work, tmp_path)
        assert result.wait() == 0, result.output
        assert len(list(out.rglob("*_disparity.png"))) == 3
