"""Stages ``evaluate_guided@set`` of experiments/guided/dvc.yaml: the learned guided fillers on
the same test holes as the default pipeline's evaluate stages, scored the same way, their rows
beside the default's (``python -m depthloop.evaluation.report`` prints both).

One ``guided_<name>`` row per guided filler (its confidence calibrated by the classical fills'
table at the default fill's level on the set) and one ``gated_<name>`` row: that filler gated by
the default fill's expected error (``depthloop.learned.gated``).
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
from depthloop.learned.filler import guided_filler
from depthloop.learned.gated import GATE_DEFAULT
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from depthloop.params import load_params
from depthloop.pipeline.evaluate import (
    confident_methods,
    evaluate,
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
    parser.add_argument("--guided", type=Path, required=True, help="folder of guided fillers")
    parser.add_argument("--confidence-table", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True)
    parser.add_argument("--plot", type=Path, required=True, help="CSV: hole MAE per method")
    parser.add_argument("--panels", type=Path, required=True)
    parser.add_argument("--frame-panels", action="store_true", help="one panel per frame")
    parser.add_argument("--group-by-city", action="store_true", help="also score per city")
    args = parser.parse_args()
    check_stage_outputs(
        [args.prepared, args.gen0, args.final, args.guided, args.confidence_table],
        folders=[(args.panels, PANEL_ENTRIES)],
        files=[(args.metrics, ".json"), (args.plot, ".csv")],
    )
    params = load_params()
    device = torch.device("cpu")  # the same threads as the default pipeline's evaluate stages
    cv2.setNumThreads(torch.get_num_threads())
    table = load_confidence_table(args.confidence_table)
    right = has_right_views(args.prepared)
    default = GATE_DEFAULT[right]
    # the table at the default fill's level on this set, as depthloop fill --confidence states it
    levels = tree_levels(args.prepared, args.gen0, table, right)
    if default in levels:
        table = table.at_level(levels[default].level)
    fillers = {}
    for name in params.guided.supervisions:
        loaded = load_checkpoint(args.guided / f"{name}.pt", GUIDED_KIND)
        fillers[f"guided_{name}"] = guided_filler(loaded, device, table=table)
        fillers[f"gated_{name}"] = guided_filler(loaded, device, table=table, gated=True)
    methods = confident_methods(fillers)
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
    metrics["confidence_levels"] = {
        name: dataclasses.asdict(level) for name, level in levels.items() if name == default
    }
    metrics["threads"] = torch.get_num_threads()
    metrics["opencv_threads"] = cv2.getNumThreads()
    write_json(args.metrics, metrics)
    write_plot(args.plot, metrics)
    write_panels(args.panels, panels)
    print_scores(metrics, list(methods), {default: levels[default]} if default in levels else None)


if __name__ == "__main__":
    run_stage("evaluate_guided", main)
