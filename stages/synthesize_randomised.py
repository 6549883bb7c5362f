"""Stage ``synthesize_randomised``: render the domain-randomised stereo Cityscapes tree."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TypeVar

from depthloop.data.synthetic.randomised import RandomisedRanges
from depthloop.errors import run_stage
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.synthesize_randomised import synthesize_randomised

T = TypeVar("T")


def low_high(values: list[T]) -> tuple[T, T]:
    """A params.yaml range ``[low, high]`` (two values: ``load_params`` checks it) as a pair."""
    low, high = values
    return low, high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, required=True, help="root of the Cityscapes tree")
    args = parser.parse_args()
    check_stage_outputs([], folders=[(args.out, TREE_ENTRIES)])
    section = load_params().randomised
    ranges = RandomisedRanges(
        fx_px=low_high(section.fx_px),
        baseline_m=low_high(section.baseline_m),
        nearest_disparity_px=low_high(section.nearest_disparity_px),
        background_disparity_px=low_high(section.background_disparity_px),
        objects=low_high(section.objects),
        plain_probability=section.plain_probability,
    )
    summary = synthesize_randomised(
        args.out,
        splits=section.frames,
        width=section.width,
        height=section.height,
        seed=section.seed,
        ranges=ranges,
        search_margin_px=section.search_margin_px,
        block_size=section.block_size,
        workers=section.workers,
    )
    invalid = 100 * summary["invalid_fraction"]
    print(
        f"synthesize_randomised: {summary['frames']} frames, mean invalid {invalid:.1f} %, "
        f"SGBM MAE {summary['sgbm_mae_px']:.3f} px, bad-1px "
        f"{100 * summary['sgbm_bad1_fraction']:.1f} % on measured pixels"
    )


if __name__ == "__main__":
    run_stage("synthesize_randomised", main)
