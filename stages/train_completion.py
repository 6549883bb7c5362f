"""Stage ``train_completion``: the paper's completion U-Net, generation 0 -> generation K.

Trains it, then scores it on the test split (``--metrics``) and times it against predict+fill.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.completion import (
    completion_config,
    score_completion,
    train_completion_unet,
)
from depthloop.pipeline.scoring import COMPLETION_TIMING, table_row
from depthloop.training.distributed import (
    init_process_group,
    is_main_process,
    relaunch_under_torchrun,
    shutdown,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation K")
    parser.add_argument("--loop-model", type=Path, required=True, help="loop model K (timing)")
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True, help="JSON: the Table 2 row")
    parser.add_argument("--scores", type=Path, required=True, help="JSON: every score")
    parser.add_argument("--resume", type=Path)
    args = parser.parse_args()
    outputs = [(args.model, ".pt"), (args.log, ".tsv"), (args.metrics, ".json")]
    outputs += [(args.scores, ".json")]
    outputs += [(args.resume, ".pt")] * bool(args.resume)
    check_stage_outputs([args.prepared, args.gen0, args.target, args.loop_model], files=outputs)
    params = load_params()
    section = params.completion
    relaunch_under_torchrun("stages.train_completion", params.train.nproc)
    init_process_group()
    main_process = is_main_process()
    try:
        train_completion_unet(
            args.prepared,
            args.gen0,
            args.target,
            args.model,
            config=completion_config(params),
            section=section,
            params={"completion": section.plain(), "loop": {"final": params.loop.final}},
            log_path=args.log,
            resume_path=args.resume,
        )
    finally:
        shutdown()
    if main_process:
        metrics = score_completion(
            args.prepared,
            args.gen0,
            args.target,
            args.model,
            args.loop_model,
            section.timing_frames,
        )
        write_json(args.scores, metrics)
        write_json(args.metrics, table_row(metrics, COMPLETION_TIMING))
        print("train_completion: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()))


if __name__ == "__main__":
    run_stage("train_completion", main)
