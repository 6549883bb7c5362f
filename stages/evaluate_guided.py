"""Stages ``evaluate_guided``, ``evaluate_guided_shifted`` and ``evaluate_guided_real`` of
experiments/guided/dvc.yaml: the learned guided fillers on the same test holes as the default
pipeline's evaluate stages, scored the same way, their rows beside the default's
(``python -m depthloop.evaluation.report`` prints both).

One ``guided_<name>`` row per guided filler (its confidence calibrated by the classical fills'
table at the default fill's level on the set) and one ``gated_<name>`` row: that filler gated by
the default fill's expected error (``depthloop.learned.gated``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import torch

from depthloop.errors import run_stage
from depthloop.fill.confidence import load_confidence_table
from depthloop.learned.filler import guided_filler
from depthloop.learned.gated import GATE_DEFAULT
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from depthloop.params import load_params
from depthloop.pipeline.evaluate import (
    add_stage_arguments,
    check_stage_arguments,
    run_stage_evaluation,
)
from depthloop.pipeline.methods import confident_methods, tree_levels
from depthloop.stereo.holes import has_right_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    add_stage_arguments(parser)
    parser.add_argument("--guided", type=Path, required=True, help="folder of guided fillers")
    parser.add_argument("--confidence-table", type=Path, required=True)
    args = parser.parse_args()
    check_stage_arguments(args, [args.guided, args.confidence_table])
    params = load_params()
    device = torch.device("cpu")  # the same threads as the default pipeline's evaluate stages
    cv2.setNumThreads(torch.get_num_threads())
    table = load_confidence_table(args.confidence_table)
    right = has_right_views(args.prepared)
    default = GATE_DEFAULT[right]
    # the table at the default fill's level on this set, as depthloop fill --confidence states it
    levels = {
        name: level
        for name, level in tree_levels(args.prepared, args.gen0, table, right).items()
        if name == default
    }
    if levels:
        table = table.at_level(levels[default].level)
    fillers = {}
    for name in params.guided.supervisions:
        loaded = load_checkpoint(args.guided / f"{name}.pt", GUIDED_KIND)
        fillers[f"guided_{name}"] = guided_filler(loaded, device, table=table)
        fillers[f"gated_{name}"] = guided_filler(loaded, device, table=table, gated=True)
    run_stage_evaluation(args, params, confident_methods(fillers), levels)


if __name__ == "__main__":
    run_stage("evaluate_guided", main)
