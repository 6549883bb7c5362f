"""Stage ``calibrate_confidence``: the expected-error table of the classical fills, fitted on
frames with ground truth that no model trains on (``depthloop.pipeline.calibrate``).

``depthloop fill --confidence`` and the evaluate stages read the table for every classical
fill; ``--metrics`` says how many pixels each fill was fitted on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.calibrate import calibrate_confidence


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=Path, required=True, help="a tree with disparity_gt/")
    parser.add_argument("--table", type=Path, required=True, help="the table (JSON) written")
    parser.add_argument("--metrics", type=Path, required=True, help="its summary (JSON)")
    args = parser.parse_args()
    check_stage_outputs([args.frames], files=[(args.table, ".json"), (args.metrics, ".json")])
    section = load_params().confidence
    table, summary = calibrate_confidence(
        args.frames,
        section.split,
        section.distance_edges_px,
        section.gap_edges_px,
        section.spread_edges_px,
        section.min_bin_pixels,
    )
    write_json(args.table, table.to_json())
    write_json(args.metrics, summary)
    print(f"calibrate_confidence: {summary['frames']} {section.split} frames, table {args.table}")


if __name__ == "__main__":
    run_stage("calibrate_confidence", main)
