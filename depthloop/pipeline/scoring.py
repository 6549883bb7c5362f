"""The inputs of ``score_frame`` for one frame of the prepared tree, and the split scored."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.evaluation.metrics import FrameInputs
from depthloop.io.cityscapes import Camera, Frame, decode_disparity, frame_path, read_disparity

SCORED_SPLIT = "test"  # metrics are computed on held-out frames only


def score_inputs(
    prepared: Path,
    frame: Frame,
    *,
    target: np.ndarray,
    predicted: np.ndarray,
    measured: np.ndarray,
    filled: np.ndarray,
) -> FrameInputs:
    """Everything ``score_frame`` needs for one frame, from uint16 codes and the prepared tree."""
    target_d, _ = decode_disparity(target)
    predicted_d, _ = decode_disparity(predicted)
    measured_d, measured_valid = decode_disparity(measured)
    filled_d, filled_valid = decode_disparity(filled)
    gt_path = frame_path(prepared, "disparity_gt", frame)
    gt_d, gt_valid = decode_disparity(read_disparity(gt_path)) if gt_path.exists() else (None, None)
    return FrameInputs(
        target=target_d,
        predicted=predicted_d,
        measured=measured_d,
        measured_valid=measured_valid,
        filled=filled_d,
        filled_valid=filled_valid,
        camera=Camera.from_json(frame_path(prepared, "camera", frame)),
        ground_truth=gt_d,
        ground_truth_valid=gt_valid,
    )
