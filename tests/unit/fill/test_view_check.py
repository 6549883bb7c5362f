"""A right view that is not the left one's pair is not trusted (``views_disagree``): the
stereo fill falls back to the map alone and says so per frame."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.command.fill import fill_tree
from depthloop.fill.classical import fill_background
from depthloop.fill.filler import classical_filler
from depthloop.fill.stereo import (
    VIEW_CHECK_MIN_PIXELS,
    VIEWS_MISMATCHED,
    VIEWS_SWAPPED,
    fill_stereo_background,
    remeasure_band,
    views_disagree,
)
from depthloop.io.cityscapes import (
    Frame,
    encode_disparity,
    frame_path,
    read_disparity,
    read_rgb,
    write_png,
)
from depthloop.stereo.matcher import measure_disparity

WIDTH, HEIGHT = 96, 40
PLANE_PX = 6  # a fronto-parallel textured plane at this disparity
SEARCH_PX = 32


def plane_pair(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, measured disparity, valid) of a textured plane at PLANE_PX."""
    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (HEIGHT, WIDTH + PLANE_PX, 3), dtype=np.uint8)
    left = np.ascontiguousarray(texture[:, :WIDTH])
    right = np.ascontiguousarray(texture[:, PLANE_PX:])  # left column x is right column x - d
    disparity, valid = measure_disparity(left, right, SEARCH_PX, 5)
    return left, right, disparity, valid


@pytest.fixture(scope="module")
def pair():
    return plane_pair(0)


def test_a_true_pair_is_trusted_and_filled_as_before(pair):
    left, right, disparity, valid = pair
    assert views_disagree(disparity, valid, left, right) is None
    remeasured = remeasure_band(disparity, valid, left, right)
    assert (remeasured[1] & ~valid).any()  # the band is matched again
    filled = fill_stereo_background(disparity, valid, left, right)
    assert not np.array_equal(filled, fill_background(disparity, valid))
    result = classical_filler("stereo_background").fill(
        encode_disparity(disparity, valid), left, right
    )
    assert result.notes == ()


def wrong_views(pair) -> dict[str, tuple[tuple[np.ndarray, np.ndarray], str]]:
    left, right, _, _ = pair
    other_left, other_right, _, _ = plane_pair(1)
    return {
        "swapped": ((right, left), VIEWS_SWAPPED),
        "another frame's right view": ((left, other_right), VIEWS_MISMATCHED),
        "the left view twice": ((left, left.copy()), VIEWS_MISMATCHED),
        "the right view upside down": ((left, np.ascontiguousarray(right[::-1])), VIEWS_MISMATCHED),
    }


@pytest.mark.parametrize(
    "case",
    [
        "swapped",
        "another frame's right view",
        "the left view twice",
        "the right view upside down",
    ],
)
def test_a_wrong_right_view_falls_back_to_the_map_alone_and_says_why(pair, case):
    (left, right), reason = wrong_views(pair)[case]
    disparity, valid = pair[2], pair[3]
    assert views_disagree(disparity, valid, left, right) == reason
    expected = fill_background(disparity, valid)
    np.testing.assert_array_equal(fill_stereo_background(disparity, valid, left, right), expected)
    result = classical_filler("stereo_background").fill(
        encode_disparity(disparity, valid), left, right
    )
    np.testing.assert_array_equal(result.disparity, encode_disparity(expected))
    assert result.notes == (reason,)


def test_too_few_measured_pixels_to_judge_are_trusted(pair):
    left, right, disparity, valid = pair
    few = np.zeros_like(valid)
    few.ravel()[np.flatnonzero(valid)[: VIEW_CHECK_MIN_PIXELS - 1]] = True
    assert views_disagree(disparity, few, right, left) is None


def test_the_command_warns_per_frame_naming_it(pair, tmp_path, capsys):
    """A tree with one frame's views swapped and another's right view from a third frame: a
    warning line names each, the true pair is filled from its right view, the summary counts."""
    left, right, disparity, valid = pair
    other_left, other_right, other_disparity, other_valid = plane_pair(1)
    root = tmp_path / "tree"
    frames = [Frame("test", "c", 0, index) for index in range(3)]
    views = [(left, right), (right, left), (other_left, right)]
    maps = [(disparity, valid), (disparity, valid), (other_disparity, other_valid)]
    for frame, (first, second), (values, measured) in zip(frames, views, maps, strict=True):
        write_png(frame_path(root, "leftImg8bit", frame), first)
        write_png(frame_path(root, "rightImg8bit", frame), second)
        write_png(frame_path(root, "disparity", frame), encode_disparity(values, measured))
    report = fill_tree(root, tmp_path / "out")
    err = capsys.readouterr().err
    good, swapped, mismatched = (frame_path(root, "disparity", frame) for frame in frames)
    assert f"depthloop: warning: {swapped}: {VIEWS_SWAPPED}" in err
    assert f"depthloop: warning: {mismatched}: {VIEWS_MISMATCHED}" in err
    assert str(good) not in err
    assert "2 warning(s) above" in report.summary
    written = [read_disparity(frame_path(tmp_path / "out", "disparity", f)) for f in frames]
    stereo = fill_stereo_background(
        disparity,
        valid,
        *(
            read_rgb(p)
            for p in (
                frame_path(root, "leftImg8bit", frames[0]),
                frame_path(root, "rightImg8bit", frames[0]),
            )
        ),
    )
    np.testing.assert_array_equal(written[0], encode_disparity(stereo))
    np.testing.assert_array_equal(written[1], encode_disparity(fill_background(disparity, valid)))


def test_the_test_trees_pairs_are_true_pairs(tmp_path, capsys):
    """The tiny trees the tests share hold right views that agree with their maps, so a test
    of the default fill runs its stereo path, not its fallback."""
    from tests.helpers import write_tiny_tree

    write_tiny_tree(tmp_path / "tree", {"test": 3})
    report = fill_tree(tmp_path / "tree", tmp_path / "out")
    assert "warning" not in capsys.readouterr().err
    assert "warning" not in report.summary and "stereo_background" in report.summary
