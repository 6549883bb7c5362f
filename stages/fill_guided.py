"""Stage ``fill_guided``: the guided generation, every frame filled by the default guided filler
(``guided.default``), with its confidence (calibrated by the classical fills' table)."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.outputs import check_stage_outputs
from depthloop.pipeline.fill_guided import fill_guided_generation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, required=True, help="a guided filler checkpoint")
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True, help="filled maps, disparity/...")
    parser.add_argument("--confidence", type=Path, required=True, help="same layout, uint16")
    parser.add_argument(
        "--confidence-table",
        type=Path,
        help="the classical fills' expected-error table (calibrate_confidence), which "
        "calibrates the confidence",
    )
    args = parser.parse_args()
    check_stage_outputs(
        [args.model, args.gen0, args.prepared, args.confidence_table],
        folders=[(args.out, TREE_ENTRIES), (args.confidence, TREE_ENTRIES)],
    )
    count = fill_guided_generation(
        args.model, args.gen0, args.prepared, args.out, args.confidence, args.confidence_table
    )
    print(f"fill_guided: {count} frames filled with {args.model}")


if __name__ == "__main__":
    run_stage("fill_guided", main)
