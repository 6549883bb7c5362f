"""Stage ``train@k``: the monocular U-Net, left RGB -> generation k-1 (Algorithm 2, one round)."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.train import train_disparity_unet
from depthloop.training.distributed import init_process_group, relaunch_under_torchrun, shutdown
from depthloop.training.fit import train_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True, help="loop iteration")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation k-1")
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--resume", type=Path, help="per-epoch resume file")
    args = parser.parse_args()
    outputs = [(args.model, ".pt"), (args.log, ".tsv")] + [(args.resume, ".pt")] * bool(args.resume)
    check_stage_outputs([args.prepared, args.target], files=outputs)
    params = load_params()
    section = params.train
    relaunch_under_torchrun("stages.train", section.nproc)
    init_process_group()
    try:
        train_disparity_unet(
            args.prepared,
            args.target,
            args.model,
            config=train_config(section),
            base_width=section.base_width,
            depth=section.depth,
            params={"train": section.plain(), "k": args.k},
            log_path=args.log,
            resume_path=args.resume,
            description=f"train@{args.k}",
        )
    finally:
        shutdown()


if __name__ == "__main__":
    run_stage("train", main)
