"""Stages ``synthesize`` and ``synthesize_shifted``: render a synthetic stereo Cityscapes tree.

``--section shifted`` renders the shifted test set: the camera and size of ``shifted`` with the
rest of ``synthesize``. With ``data.source: cityscapes``, ``synthesize`` renders nothing: the
output is a one-file placeholder, since ``prepare`` reads ``data.root`` instead (the shifted set
is still rendered: it tests any run's fillers on a camera they never saw).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.synthesize import PLACEHOLDER_FILE, synthesize, write_placeholder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, required=True, help="root of the Cityscapes tree")
    parser.add_argument("--section", default="synthesize", choices=("synthesize", "shifted"))
    args = parser.parse_args()
    params = load_params()
    check_stage_outputs([], folders=[(args.out, (*TREE_ENTRIES, PLACEHOLDER_FILE))])
    if args.section == "synthesize" and params.data.source != "synthetic":
        write_placeholder(args.out, params.data.source)
        print(f"synthesize: data.source is {params.data.source}; nothing rendered")
        return
    section = params.synthesize
    if args.section == "shifted":
        section = section.model_copy(update=params.shifted.model_dump())
    summary = synthesize(
        args.out,
        splits=section.frames,
        width=section.width,
        height=section.height,
        seed=section.seed,
        baseline_m=section.baseline_m,
        fx_px=section.fx_px,
        max_disparity=section.max_disparity,
        block_size=section.block_size,
        workers=section.workers,
    )
    invalid = 100 * summary["invalid_fraction"]
    print(
        f"{args.section}: {summary['frames']} frames, mean invalid {invalid:.1f} %, "
        f"SGBM MAE {summary['sgbm_mae_px']:.3f} px, bad-1px "
        f"{100 * summary['sgbm_bad1_fraction']:.1f} % on measured pixels"
    )


if __name__ == "__main__":
    run_stage("synthesize", main)
