"""``calibrate_confidence``: the expected-error table of the classical fills
(``depthloop.fill.confidence``), fitted on frames with ground truth that no model trains on.

Every classical fill of ``depthloop.fill.filler.CLASSICAL_FILLS`` fills every frame of one split
of a Cityscapes tree with ``disparity_gt/`` (and ``rightImg8bit/`` for the stereo fills); the
|error| of each hole pixel with ground truth is binned by the features its confidence reads
(``classical_parts``), and ``fit_table`` turns the sums into the table. Each fill's MAE at
the frames' measured pixels hidden in their kinds of hole goes with it (``hidden_mae``: the
reference of a tree's level, ``depthloop.fill.level``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from depthloop.errors import file_error
from depthloop.fill.confidence import Bins, ConfidenceTable, ErrorSums, fit_table
from depthloop.fill.filler import CLASSICAL_FILLS, classical_parts
from depthloop.fill.level import hidden_error, level_rng
from depthloop.fill.stereo import STEREO_FILLS
from depthloop.io.cityscapes import (
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.stereo.holes import RIGHT_VIEWS, has_right_views


def calibrate_confidence(
    tree: Path,
    split: str,
    distance_edges: list[float],
    gap_edges: list[float],
    spread_edges: list[float],
    min_pixels: int,
) -> tuple[ConfidenceTable, dict]:
    """Fit the table on the ``split`` frames of ``tree``; return it and a summary per fill
    (scored hole pixels, their MAE, and the matched-again share for a stereo fill)."""
    frames = read_frame_index(tree / "frames.csv", [split])
    if not frames:
        raise file_error(tree / "frames.csv", f"lists no {split} frame to calibrate on")
    names = [n for n in CLASSICAL_FILLS if n not in STEREO_FILLS or has_right_views(tree)]
    if len(names) < len(CLASSICAL_FILLS):
        raise file_error(tree, f"has no {RIGHT_VIEWS}/, which the stereo fills read")
    bins = Bins(
        *(np.asarray(edges, np.float64) for edges in (distance_edges, gap_edges, spread_edges))
    )
    if any(np.any(np.diff(edges) <= 0) for edges in (bins.distance, bins.gap, bins.spread)):
        raise file_error(tree, "confidence bin edges must rise; fix params.yaml's confidence")
    sums = {name: ErrorSums.empty(bins) for name in names}
    hidden = {name: [0.0, 0] for name in names}  # |error| sum and pixels, hidden measurements
    for index, frame in enumerate(tqdm(frames, desc="calibrate_confidence")):
        gt_path = frame_path(tree, "disparity_gt", frame)
        if not gt_path.is_file():
            raise file_error(gt_path, "missing: the calibration frames need their ground truth")
        disparity, valid = decode_disparity(read_disparity(frame_path(tree, "disparity", frame)))
        truth, truth_valid = decode_disparity(read_disparity(gt_path))
        rgb = read_rgb(frame_path(tree, "leftImg8bit", frame))
        right = read_rgb(frame_path(tree, RIGHT_VIEWS, frame))
        if not valid.any():
            continue  # nothing any fill starts from
        scored = ~valid & truth_valid
        for name in names:
            parts = classical_parts(name, disparity, valid, rgb, right)
            error = np.abs(parts.filled - truth)
            sums[name].add(
                parts.features, error, scored, bins, parts.remeasured, parts.nearby_surface
            )
            error_sum, pixels = hidden_error(name, disparity, valid, rgb, right, level_rng(index))
            hidden[name][0] += error_sum
            hidden[name][1] += pixels
    hidden_mae = {name: total / max(pixels, 1) for name, (total, pixels) in hidden.items()}
    table = fit_table(sums, bins, min_pixels, hidden_mae)
    summary: dict[str, Any] = {"frames": len(frames), "split": split}
    for name, total in sums.items():
        pixels = total.two_sided_count.sum() + total.one_sided_count.sum()
        summary[name] = {
            "pixels": int(pixels + total.remeasured_count + total.nearby_surface_count),
            "hidden_pixels": int(hidden[name][1]),
            "hidden_mae_px": hidden_mae[name],
        }
        if total.remeasured_count:
            summary[name]["remeasured_pixels"] = total.remeasured_count
            summary[name]["remeasured_mae_px"] = total.remeasured / total.remeasured_count
        if total.nearby_surface_count:
            summary[name]["nearby_surface_pixels"] = total.nearby_surface_count
            summary[name]["nearby_surface_mae_px"] = (
                total.nearby_surface / total.nearby_surface_count
            )
    return table, summary
