"""Stages ``evaluate``, ``evaluate_shifted`` and ``evaluate_real``: every classical fill and the
paper's networks on the same test holes, scored honestly (``evaluate_shifted``: on the shifted
camera, ``evaluate_real``: on the real frames, both without ``--final``). ``--plot`` also
writes each method's hole MAE as a CSV that ``dvc plots show`` draws as a bar chart.

The methods and both scoring protocols are described in ``depthloop.pipeline.evaluate``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import cv2
import torch

from depthloop.errors import run_stage
from depthloop.fill.confidence import load_confidence_table
from depthloop.io.outputs import check_stage_outputs, write_json
from depthloop.io.panels import PANEL_ENTRIES
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND, load_checkpoint
from depthloop.params import load_params
from depthloop.pipeline.evaluate import (
    baseline_methods,
    evaluate,
    network_methods,
    print_scores,
    tree_levels,
    write_panels,
    write_plot,
)
from depthloop.stereo.holes import has_right_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument(
        "--final", type=Path, help="generation K (absent: frames the loop never saw)"
    )
    parser.add_argument("--loop-model", type=Path, required=True, help="loop model K")
    parser.add_argument("--completion-model", type=Path, required=True)
    parser.add_argument(
        "--confidence-table",
        type=Path,
        help="the classical fills' expected-error table (calibrate_confidence): their confidence",
    )
    parser.add_argument("--metrics", type=Path, required=True)
    parser.add_argument("--plot", type=Path, required=True, help="CSV: hole MAE per method")
    parser.add_argument("--panels", type=Path, required=True)
    parser.add_argument(
        "--frame-panels",
        action="store_true",
        help="one panel per frame with every method (default: one per method of one frame)",
    )
    parser.add_argument(
        "--group-by-city",
        action="store_true",
        help="also score every method per city of the frames (the real tree: one per matcher)",
    )
    args = parser.parse_args()
    inputs = [args.prepared, args.gen0, args.final, args.loop_model, args.completion_model]
    check_stage_outputs(
        inputs,
        folders=[(args.panels, PANEL_ENTRIES)],
        files=[(args.metrics, ".json"), (args.plot, ".csv")],
    )
    params = load_params()
    device = torch.device("cpu")  # every method on the same threads of the same device
    cv2.setNumThreads(torch.get_num_threads())
    table = None if args.confidence_table is None else load_confidence_table(args.confidence_table)
    right = has_right_views(args.prepared)
    # the table at the scored tree's own level, as depthloop fill --confidence states it
    levels = None if table is None else tree_levels(args.prepared, args.gen0, table, right)
    methods = baseline_methods(right, table, levels) | network_methods(
        load_checkpoint(args.loop_model, LOOP_KIND),
        load_checkpoint(args.completion_model, COMPLETION_KIND),
        args.final,
        device,
    )
    metrics, panels = evaluate(
        args.prepared,
        args.gen0,
        args.final,
        methods,
        donor_offset=params.evaluate.donor_offset,
        panel_frame=params.evaluate.panel_frame,
        timing_frames=params.completion.timing_frames,
        frame_panels=args.frame_panels,
        group_by_city=args.group_by_city,
    )
    if levels is not None:
        metrics["confidence_levels"] = {
            name: dataclasses.asdict(level) for name, level in levels.items()
        }
    metrics["threads"] = torch.get_num_threads()
    metrics["opencv_threads"] = cv2.getNumThreads()
    write_json(args.metrics, metrics)
    write_plot(args.plot, metrics)
    write_panels(args.panels, panels)
    print_scores(metrics, list(methods), levels)


if __name__ == "__main__":
    run_stage("evaluate", main)
