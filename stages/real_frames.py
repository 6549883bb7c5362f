"""Stage ``real_frames``: real stereo pairs with ground truth, shipped inside installed
packages, written as a Cityscapes test tree, each measured by the project's SGBM code and by
the other matchers of ``real.matchers`` (a city each).

A test set only: ``evaluate_real`` scores every fill on it; no model trains on it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.real_frames import write_real_tree


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, required=True, help="root of the Cityscapes tree")
    args = parser.parse_args()
    check_stage_outputs([], folders=[(args.out, TREE_ENTRIES)])
    params = load_params()
    summary = write_real_tree(
        args.out, params.real.frames, params.synthesize.block_size, params.real.matchers
    )
    for city, rows in summary.items():
        for name, row in rows.items():
            print(f"real_frames {city} {name}: " + json.dumps(row))


if __name__ == "__main__":
    run_stage("real_frames", main)
