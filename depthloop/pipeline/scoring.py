"""The inputs of ``score_frame`` for one frame of the prepared tree, and the split scored."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.errors import file_error
from depthloop.evaluation.metrics import FrameInputs
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    decode_disparity,
    frame_path,
    read_disparity,
    read_rgb,
)
from depthloop.stereo.holes import RIGHT_VIEWS

SCORED_SPLIT = "test"  # metrics are computed on held-out frames only
# the paper's Table 2, a row per iteration plus the completion row, as plain `dvc metrics show`
# prints it (one file per row, these fields only, so it fits 160 columns): Eq. 3 against the
# model's own target, Eq. 4, Eq. 3 on measured pixels only, the error on the hole pixels
# against ground truth, and the field's delta < 1.25 in metres. Every other score of the stage
# goes to its scores file.
TABLE_FIELDS = (
    "accuracy",
    "corrected_pixels",
    "measured_accuracy",
    "hole_mae_px",
    "hole_bad1_pct",
    "delta1",
)
# the completion row adds the paper's speed claim, its ms/frame against predict + fill: row
# field -> the scores' field (a shorter name, so the table stays within 160 columns)
COMPLETION_TIMING = {"ms_per_frame": "ms_per_frame", "predict_fill_ms": "predict_fill_ms_per_frame"}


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


def table_row(scores: dict, timing: dict[str, str] | None = None) -> dict:
    """The Table 2 row of a stage's ``scores``: ``TABLE_FIELDS``, then ``timing``'s fields
    (row field -> scores field) where given."""
    row = {field: scores[field] for field in TABLE_FIELDS}
    return row | {field: scores[source] for field, source in (timing or {}).items()}


def read_scored_frame(
    prepared: Path, gen0: Path, frame: Frame, right: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Measured codes, RGB and (with ``right``) right RGB of one frame, checked to match in
    size and to hold a measurement."""
    path = frame_path(gen0, "disparity", frame)
    measured = read_disparity(path)
    views = ("leftImg8bit", RIGHT_VIEWS) if right else ("leftImg8bit",)
    images = [read_rgb(frame_path(prepared, view, frame)) for view in views]
    for image in images:
        if image.shape[:2] != measured.shape:
            raise file_error(
                path,
                f"size {measured.shape[1]}x{measured.shape[0]} does not match its RGB image "
                f"({image.shape[1]}x{image.shape[0]})",
            )
    if not (measured > 0).any():
        raise file_error(path, "has no measured pixel: no method has anything to fill from")
    return measured, images[0], images[1] if right else None
