"""The guided filler with the classical fills' table: its calibrated confidence, and the gated
fill (the guided filler's value or the default's at each hole, by the lower expected error)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from depthloop.command.fillers import ExpectedErrors, FillerOptions, load_filler, make_filler
from depthloop.errors import DepthloopError
from depthloop.fill.classical import fill_background
from depthloop.fill.confidence import confidence_from_scale, scale_from_confidence
from depthloop.fill.filler import CLASSICAL_FILLS
from depthloop.fill.stereo import fill_stereo_background
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.learned.gated import GATE_DEFAULT, gate_fills
from tests.helpers import tiny_confidence_table, tiny_guided_checkpoint, tiny_loop_checkpoint


@pytest.fixture
def pair():
    """A textured plane at 6 px seen by both views: a left band and an interior hole."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (40, 86, 3), dtype=np.uint8)
    left, right = texture[:, :-6].copy(), texture[:, 6:].copy()
    valid = np.ones((40, 80), bool)
    valid[:, :20] = False
    valid[10:20, 40:50] = False
    valid[25:30, 30:70] = False
    codes = encode_disparity(np.full((40, 80), 6.0, np.float32), valid)
    return codes, left, right


@pytest.fixture(params=[True, False], ids=["right view", "left only"])
def plain_fill(pair, tmp_path, request):
    """A tiny guided checkpoint, the right view or None, and its fill of ``pair`` without a
    table."""
    codes, left, right = pair
    view = right if request.param else None
    checkpoint = tiny_guided_checkpoint(tmp_path / "g.pt", (80, 40))
    return checkpoint, view, load_filler(checkpoint, "cpu").fill(codes, left, view)


def test_the_gate_keeps_the_fill_that_expects_the_lower_error():
    guided = np.array([[100, 200, 300, 400]], np.uint16)
    guided_confidence = confidence_from_scale(np.array([[0.0, 1.0, 2.0, 3.0]], np.float32))
    holes = np.array([1, 2, 3])
    default = np.array([1.0, 2.0, 3.0], np.float32)  # px
    expected = np.array([0.5, 2.0, 4.0], np.float32)  # below, tied with, above the guided b
    codes, confidence = gate_fills(guided, guided_confidence, default, expected, holes)
    np.testing.assert_array_equal(codes, [[100, encode_disparity(np.float32(1.0)), 300, 400]])
    np.testing.assert_allclose(scale_from_confidence(confidence), [[0.0, 0.5, 2.0, 3.0]], atol=1e-5)
    assert guided[0, 1] == 200  # the inputs are not changed


def test_a_confident_default_is_the_default_fill_and_a_doubtful_one_the_guided(
    pair, plain_fill, tmp_path
):
    codes, left, right = pair
    checkpoint, view, guided = plain_fill
    sure_table = tiny_confidence_table(tmp_path / "a", 0)
    unsure_table = tiny_confidence_table(tmp_path / "b", 1e6)
    sure = make_filler(
        FillerOptions(
            "guided", checkpoint, device="cpu", expected=ExpectedErrors(sure_table), gated=True
        )
    )
    unsure = make_filler(
        FillerOptions(
            "guided", checkpoint, device="cpu", expected=ExpectedErrors(unsure_table), gated=True
        )
    )
    assert sure.name == "gated" and sure.gives_confidence and sure.reads_right
    disparity, valid = decode_disparity(codes)
    default = (
        fill_stereo_background(disparity, valid, left, right)
        if view is not None
        else fill_background(disparity, valid)
    )
    kept = sure.fill(codes, left, view)
    # the guided filler keeps the re-matched band pixels as measured: there the two agree
    np.testing.assert_array_equal(kept.disparity, encode_disparity(default))
    holes = guided.confidence < 1
    assert kept.confidence is not None and np.all(kept.confidence[holes] == 1.0)  # b = 0 px
    doubted = unsure.fill(codes, left, view)
    np.testing.assert_array_equal(doubted.disparity, guided.disparity)
    np.testing.assert_array_equal(doubted.confidence, guided.confidence)
    assert GATE_DEFAULT[view is not None] in CLASSICAL_FILLS


def test_only_a_guided_checkpoint_is_gated_and_the_table_must_hold_the_default(tmp_path):
    table = tiny_confidence_table(tmp_path / "t.json", 1.0)
    loop = tiny_loop_checkpoint(tmp_path / "loop.pt")
    with pytest.raises(DepthloopError, match="loop.pt.*only a guided filler is gated"):
        make_filler(
            FillerOptions("loop", loop, device="cpu", expected=ExpectedErrors(table), gated=True)
        )
    # without the gate a loop checkpoint reads no table: it gives no confidence
    assert not make_filler(
        FillerOptions("loop", loop, device="cpu", expected=ExpectedErrors(table))
    ).gives_confidence
    with pytest.raises(DepthloopError, match="pass its table"):
        make_filler(
            FillerOptions(
                "guided", tiny_guided_checkpoint(tmp_path / "g0.pt"), device="cpu", gated=True
            )
        )
    data = json.loads(table.read_text())
    del data["fills"]["background"]
    table.write_text(json.dumps(data))
    guided = tiny_guided_checkpoint(tmp_path / "g.pt")
    with pytest.raises(DepthloopError, match="t.json.*no entry for the background fill"):
        make_filler(FillerOptions("guided", guided, device="cpu", expected=ExpectedErrors(table)))


def test_the_calibrated_confidence_is_the_geometric_mean_of_the_two_expected_errors(
    pair, plain_fill, tmp_path
):
    codes, left, _ = pair
    checkpoint, view, guided = plain_fill
    calibrated = make_filler(
        FillerOptions(
            "guided",
            checkpoint,
            device="cpu",
            expected=ExpectedErrors(tiny_confidence_table(tmp_path / "t", 4.0)),
        )
    )
    assert calibrated.name == "guided" and calibrated.gives_confidence and calibrated.reads_right
    filled = calibrated.fill(codes, left, view)
    np.testing.assert_array_equal(filled.disparity, guided.disparity)  # the same fill
    assert guided.confidence is not None and filled.confidence is not None
    holes = guided.confidence < 1  # the holes the network filled
    assert holes.any()
    network = scale_from_confidence(guided.confidence[holes])
    np.testing.assert_allclose(
        scale_from_confidence(filled.confidence[holes]), np.sqrt(network * 4.0), rtol=1e-4
    )
    # measured pixels, and the band pixels matched again, stay at confidence 1
    np.testing.assert_array_equal(filled.confidence[~holes], 1.0)


def test_occlusion_like_holes_take_the_far_side_and_the_table_s_confidence(tmp_path):
    """A hole as wide as the jump across it, the far side on its left, is filled with the far
    side's disparity by the guided filler, calibrated, gated or neither, and the calibrated and
    the gated confidence there are the table's own: the fill is the default's value."""
    rng = np.random.default_rng(3)
    left = rng.integers(0, 256, (40, 80, 3), dtype=np.uint8)
    disparity = np.where(np.arange(80) < 50, 6.0, 12.0).astype(np.float32)[None].repeat(40, 0)
    valid = np.ones((40, 80), bool)
    valid[:, :20] = False  # the band
    valid[10:20, 44:50] = False  # 6 px wide, a 6 px jump, far on the left: occlusion-like
    valid[25:30, 30:36] = False  # on the plane: not occlusion-like
    codes = encode_disparity(disparity, valid)
    checkpoint = tiny_guided_checkpoint(tmp_path / "g.pt", (80, 40))
    table = tiny_confidence_table(tmp_path / "t", 4.0)
    plain = load_filler(checkpoint, "cpu").fill(codes, left)
    calibrated = make_filler(
        FillerOptions("guided", checkpoint, device="cpu", expected=ExpectedErrors(table))
    ).fill(codes, left)
    # a table that expects more error than the network anywhere: the gate keeps every guided
    # value, and at the occlusion-like holes states the table's error, not the network's
    doubtful = tiny_confidence_table(tmp_path / "doubtful", 1000.0)
    gated = make_filler(
        FillerOptions(
            "guided", checkpoint, device="cpu", expected=ExpectedErrors(doubtful), gated=True
        )
    )
    gated_fill = gated.fill(codes, left)
    occlusion = np.zeros_like(valid)
    occlusion[10:20, 44:50] = True
    for filled in (plain, calibrated, gated_fill):
        np.testing.assert_array_equal(decode_disparity(filled.disparity)[0][occlusion], 6.0)
    assert calibrated.confidence is not None and plain.confidence is not None
    assert gated_fill.confidence is not None
    np.testing.assert_allclose(calibrated.confidence[occlusion], confidence_from_scale(4.0))
    np.testing.assert_allclose(gated_fill.confidence[occlusion], confidence_from_scale(1000.0))
    np.testing.assert_array_equal(gated_fill.disparity, plain.disparity)
    # elsewhere the network's mixture and the geometric mean of the two expected errors
    other = ~valid & ~occlusion
    network = scale_from_confidence(plain.confidence[other])
    np.testing.assert_allclose(
        scale_from_confidence(calibrated.confidence[other]), np.sqrt(network * 4.0), rtol=1e-4
    )


def test_at_a_level_the_gate_keeps_the_same_values_and_states_the_table_times_it(
    pair, plain_fill, tmp_path
):
    codes, left, _ = pair
    checkpoint, view, guided = plain_fill
    holes = guided.confidence < 1
    # the table's error: the median of the network's, so that each wins at some holes
    middle = float(np.median(scale_from_confidence(guided.confidence[holes])))
    table = tiny_confidence_table(tmp_path / "t", middle)
    fills = {}
    for level in (1.0, 0.25):
        for gated in (True, False):
            filler = make_filler(
                FillerOptions(
                    "guided",
                    checkpoint,
                    device="cpu",
                    expected=ExpectedErrors(table, level),
                    gated=gated,
                )
            )
            fills[level, gated] = filler.fill(codes, left, view)
    for gated in (True, False):
        # the same values at every level: the gate compares the fitted errors
        np.testing.assert_array_equal(fills[1.0, gated].disparity, fills[0.25, gated].disparity)
    at_one, at_quarter = (
        scale_from_confidence(fills[level, True].confidence[holes]) for level in (1.0, 0.25)
    )
    took_default = np.isclose(at_one, middle, rtol=1e-4) & np.isclose(at_quarter, middle / 4)
    # where the default is kept its error is stated at the level, the network's as it is
    assert took_default.any() and (at_one < middle).any()  # both values are kept somewhere
    kept = at_one < middle
    assert took_default.sum() + kept.sum() == holes.sum()
    np.testing.assert_allclose(at_quarter[kept], at_one[kept], rtol=1e-5)
    # the calibrated confidence: the geometric mean with the table at the level
    calibrated = [scale_from_confidence(fills[k, False].confidence[holes]) for k in (1.0, 0.25)]
    np.testing.assert_allclose(calibrated[1], calibrated[0] * 0.5, rtol=1e-4)
