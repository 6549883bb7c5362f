"""Each metric against small hand-computed tables."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from depthloop.accuracy import accuracy
from depthloop.evaluation.metrics import (
    MAX_DEPTH_M,
    FrameInputs,
    calibration,
    corrected_pixels,
    depth_errors,
    disparity_to_depth,
    score_frame,
    summarise,
)
from depthloop.io.cityscapes import (
    Camera,
)

CAMERA = Camera(baseline=0.2, fx=100.0, fy=100.0, u0=0.0, v0=0.0)  # B * fx = 20 m px


@pytest.mark.parametrize(
    ("target", "predicted", "mask", "expected"),
    [
        ([[4, 0], [2, 2]], [[4, 0], [2, 2]], None, 100.0),  # perfect
        ([[4, 0], [2, 2]], [[3, 1], [2, 2]], None, 75.0),  # |1| + |1| over 8
        ([[4, 0], [2, 2]], [[3, 1], [2, 2]], [[1, 0], [1, 1]], 87.5),  # hole excluded: 1 / 8
        ([[1, 1], [1, 1]], [[3, 3], [3, 3]], None, -100.0),  # error can exceed the sum
        ([[0, 0], [0, 0]], [[1, 1], [1, 1]], None, float("nan")),  # all holes: undefined
    ],
)
def test_accuracy_eq3_table(target, predicted, mask, expected):
    mask = None if mask is None else np.array(mask, bool)
    value = accuracy(np.array(target, float), np.array(predicted, float), mask)
    assert (math.isnan(value) and math.isnan(expected)) or value == pytest.approx(expected)


def test_corrected_pixels_eq4_is_a_ratio_of_means():
    # image 1: 4 holes, 3 corrected; image 2: 0 holes; image 3: 6 holes, 0 corrected
    assert corrected_pixels(np.array([4, 0, 6]), np.array([3, 0, 0])) == pytest.approx(30.0)
    assert math.isnan(corrected_pixels(np.array([0, 0]), np.array([0, 0])))


def test_depth_from_disparity_with_cap():
    depth = disparity_to_depth(np.array([20.0, 1.0, 0.1, 0.0]), CAMERA)
    np.testing.assert_allclose(depth, [1.0, 20.0, MAX_DEPTH_M, MAX_DEPTH_M])


def test_depth_errors_table():
    reference = np.array([20.0, 10.0, 5.0, 4.0])  # depths 1, 2, 4, 5 m
    predicted = np.array([20.0, 20.0, 5.0, 2.0])  # depths 1, 1, 4, 10 m
    errors = depth_errors(predicted, reference, np.array([1, 1, 1, 0], bool), CAMERA)
    assert errors["absrel"] == pytest.approx((0 + 0.5 + 0) / 3)
    assert errors["rmse_m"] == pytest.approx(math.sqrt(1 / 3))
    assert errors["delta1"] == pytest.approx(200 / 3)  # ratio 2 fails, others pass


def frame_inputs(measured, measured_valid, filled, filled_valid, truth, predicted=None):
    arrays = [np.array(a, np.float32) for a in (measured, filled, truth)]
    measured, filled, truth = arrays
    predicted = filled if predicted is None else np.array(predicted, np.float32)
    return FrameInputs(
        target=measured,
        predicted=predicted,
        measured=measured,
        measured_valid=np.array(measured_valid, bool),
        filled=filled,
        filled_valid=np.array(filled_valid, bool),
        camera=CAMERA,
        ground_truth=truth,
        ground_truth_valid=np.ones(truth.shape, bool),
    )


def test_hole_errors_count_unfilled_holes_as_wrong():
    inputs = frame_inputs(
        measured=[[10, 0, 0, 0]],
        measured_valid=[[1, 0, 0, 0]],
        filled=[[10, 10, 7.5, 0]],
        filled_valid=[[1, 1, 1, 0]],
        truth=[[10, 10, 10, 10]],
    )
    summary = summarise([score_frame(inputs)])
    assert summary["hole_mae_px"] == pytest.approx((0 + 2.5 + 10) / 3)
    assert summary["hole_bad1_pct"] == pytest.approx(200 / 3)
    assert summary["hole_unfilled_pct"] == pytest.approx(100 / 3)
    assert summary["corrected_pixels"] == pytest.approx(200 / 3)
    # depth: truth 2 m; fills 2 m and 20/7.5 m; unfilled is left out of AbsRel
    assert summary["hole_absrel"] == pytest.approx((0 + (20 / 7.5 - 2) / 2) / 2)


def test_hole_errors_by_kind_pool_each_kind_over_frames():
    """Each kind's MAE and share pool its scored holes over the frames; a kind without a hole
    in any frame reads NaN, and the frames' other fields do not change."""
    truth = [[10, 10, 10, 10, 10]]
    first = frame_inputs(
        [[10, 0, 0, 0, 10]], [[1, 0, 0, 0, 1]], [[10, 9, 7, 13, 10]], [[1] * 5], truth
    )
    second = frame_inputs(
        [[0, 10, 0, 10, 10]], [[0, 1, 0, 1, 1]], [[14, 10, 8, 10, 10]], [[1] * 5], truth
    )
    masks = [
        {
            "occlusion": np.array([[0, 1, 0, 0, 0]], bool),
            "other": np.array([[0, 0, 1, 1, 0]], bool),
            "empty": np.zeros((1, 5), bool),
        },
        {
            "occlusion": np.array([[1, 0, 1, 0, 0]], bool),
            "other": np.zeros((1, 5), bool),
            "empty": np.zeros((1, 5), bool),
        },
    ]
    plain = summarise([score_frame(first), score_frame(second)])
    split = summarise(
        [
            score_frame(dataclasses.replace(inputs, kind_masks=kinds))
            for inputs, kinds in zip((first, second), masks, strict=True)
        ]
    )
    # occlusion: errors 1 (first frame), 4 and 2 (second); other: 3 and 3 (first frame)
    assert split["by_kind_occlusion_hole_mae_px"] == pytest.approx((1 + 4 + 2) / 3)
    assert split["by_kind_other_hole_mae_px"] == pytest.approx(3.0)
    assert split["by_kind_occlusion_pct_of_holes"] == pytest.approx(60.0)
    assert split["by_kind_other_pct_of_holes"] == pytest.approx(40.0)
    assert math.isnan(split["by_kind_empty_hole_mae_px"])
    assert split["by_kind_empty_pct_of_holes"] == 0.0
    assert {k: v for k, v in split.items() if not k.startswith("by_kind_")} == plain


def test_summary_of_no_hole_and_all_hole_frames():
    no_holes = frame_inputs([[5, 5]], [[1, 1]], [[5, 5]], [[1, 1]], [[5, 5]], predicted=[[4, 6]])
    all_holes = frame_inputs([[0, 0]], [[0, 0]], [[3, 0]], [[1, 0]], [[4, 4]], predicted=[[3, 0]])
    rows = [score_frame(no_holes), score_frame(all_holes)]
    summary = summarise(rows)
    assert summary["accuracy"] == pytest.approx(80.0)  # the all-hole frame's target sums to 0
    assert summary["measured_accuracy"] == pytest.approx(80.0)
    assert summary["corrected_pixels"] == pytest.approx(50.0)
    assert summary["invalid_pixels_mean"] == pytest.approx(1.0)
    assert summary["hole_mae_px"] == pytest.approx((1 + 4) / 2)
    with pytest.raises(ValueError):
        summarise([])


def test_calibration_table():
    errors = np.array([1.0, 2.0, 3.0, 4.0])
    scores = calibration(errors, np.array([0.5, 1.0, 1.5, 2.0]))
    assert scores["expected_error_px"] == pytest.approx(1.25)
    assert scores["expected_over_mae"] == pytest.approx(0.5)
    assert scores["spearman_b_error"] == pytest.approx(1.0)
