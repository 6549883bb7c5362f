"""Stage ``train_guided@name``: the guided filler with one supervision (``guided.supervisions``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import DepthloopError, run_stage
from depthloop.io.guards import check_stage_outputs
from depthloop.learned.train import guided_config, train_guided_filler
from depthloop.params import load_params
from depthloop.training.distributed import init_process_group, relaunch_under_torchrun, shutdown


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--name", required=True, help="a key of guided.supervisions")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--resume", type=Path, help="per-epoch resume file")
    parser.add_argument(
        "--randomised",
        type=Path,
        help="tree of domain-randomised scenes, trained on too when guided.use_randomised",
    )
    args = parser.parse_args()
    outputs = [(args.model, ".pt"), (args.log, ".tsv")] + [(args.resume, ".pt")] * bool(args.resume)
    inputs = [args.prepared, args.gen0] + [args.randomised] * bool(args.randomised)
    check_stage_outputs(inputs, files=outputs)
    params = load_params()
    section = params.guided
    if args.name not in section.supervisions:
        raise DepthloopError(
            f"--name {args.name}: not a key of guided.supervisions {list(section.supervisions)}"
        )
    extra_trees: tuple[Path, ...] = ()
    if section.use_randomised:
        if args.randomised is None:
            raise DepthloopError(
                "guided.use_randomised is true: pass the randomised tree with --randomised"
            )
        extra_trees = (args.randomised,)
    relaunch_under_torchrun("stages.train_guided", params.train.nproc)
    init_process_group()
    try:
        train_guided_filler(
            args.prepared,
            args.gen0,
            args.model,
            supervision=section.supervisions[args.name],
            config=guided_config(params),
            base_width=section.base_width,
            depth=section.depth,
            separable=section.separable,
            photometric_weight=section.photometric_weight,
            residual_fraction=section.residual_fraction,
            params={"guided": section.plain(), "name": args.name},
            log_path=args.log,
            resume_path=args.resume,
            description=f"train_guided@{args.name}",
            extra_trees=extra_trees,
        )
    finally:
        shutdown()


if __name__ == "__main__":
    run_stage("train_guided", main)
