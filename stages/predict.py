"""Stage ``predict@k``: the loop model's disparity for every frame (Cityscapes uint16)."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.predict import predict_generation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True)
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    check_stage_outputs([args.model, args.prepared], folders=[(args.out, TREE_ENTRIES)])
    params = load_params()
    section = params.predict
    predict_generation(
        args.model,
        args.prepared,
        args.out,
        batch_size=section.batch_size,
        workers=section.workers,
        device=params.train.device,
        description=f"predict@{args.k}",
    )


if __name__ == "__main__":
    run_stage("predict", main)
