"""Stages ``evaluate``, ``evaluate_shifted`` and ``evaluate_real``: every classical fill and the
paper's networks on the same test holes, scored honestly (``evaluate_shifted``: on the shifted
camera, ``evaluate_real``: on the real frames, both without ``--final``). ``--plot`` also
writes each method's hole MAE as a CSV that ``dvc plots show`` draws as a bar chart.

The methods and the scoring protocols are described in ``depthloop.pipeline.evaluate``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import torch

from depthloop.errors import run_stage
from depthloop.fill.confidence import load_confidence_table
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND, load_checkpoint
from depthloop.params import load_params
from depthloop.pipeline.evaluate import (
    add_stage_arguments,
    check_stage_arguments,
    run_stage_evaluation,
)
from depthloop.pipeline.methods import baseline_methods, network_methods, tree_levels
from depthloop.stereo.holes import has_right_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    add_stage_arguments(parser)
    parser.add_argument("--loop-model", type=Path, required=True, help="loop model K")
    parser.add_argument("--completion-model", type=Path, required=True)
    parser.add_argument(
        "--confidence-table",
        type=Path,
        help="the classical fills' expected-error table (calibrate_confidence): their confidence",
    )
    args = parser.parse_args()
    check_stage_arguments(args, [args.loop_model, args.completion_model])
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
    run_stage_evaluation(args, params, methods, levels)


if __name__ == "__main__":
    run_stage("evaluate", main)
