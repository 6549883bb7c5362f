"""Time a list of completion designs (width, depth, separable convolutions) at 480x320 in
torch eager and ONNX Runtime, batch 1, round-robin in one run; given the pipeline's data, train
each with the pipeline's code and score it on the test split. Weights are random for the
timing: the time of a forward pass does not depend on them.

    python -m tools.tradeoff [--prepared data/prepared --gen0 data/gen_0
        --target data/gen_5 --loop-model models/unet_5.pt --train-epochs 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import torch

from depthloop.errors import DepthloopError, run_stage
from depthloop.io.atomic import write_json
from depthloop.io.guards import check_stage_outputs
from depthloop.network.checkpoint import COMPLETION_KIND
from depthloop.network.encodings import input_channels
from depthloop.params import load_params
from depthloop.pipeline.completion import (
    completion_config,
    score_completion,
    train_completion_unet,
)
from tools.bench_common import (
    RUNS,
    TORCH_THREADS,
    add_size_argument,
    header,
    load_average,
    measure,
)
from tools.bench_networks import (
    COMPLETION_TARGET_MS,
    HEIGHT,
    WIDTH,
    checked_size,
    design_name,
    network_rows,
    random_frames,
    random_model,
)

ACCURACY_BUDGET = 0.5  # accuracy points a faster design may lose against the base-16 U-Net
SCORED_KEYS = ("accuracy", "measured_accuracy", "hole_mae_px")  # hole_mae_px: synthetic data only
# (base_width, depth, separable); the first is the reference the accuracy loss is measured from
TRADEOFF_DESIGNS = [
    (16, 4, False),
    (16, 4, True),
    (16, 3, False),
    (16, 3, True),
    (12, 4, False),
    (12, 4, True),
    (12, 3, False),
    (12, 3, True),
    (8, 4, False),
    (8, 4, True),
    (8, 3, False),
    (8, 3, True),
]


@dataclass(frozen=True)
class TrainingData:
    """What the trade-off needs to train and score each design as the pipeline does."""

    prepared: Path
    gen0: Path
    target: Path
    loop_model: Path
    epochs: int


def train_and_score(data: TrainingData, model_args: dict, workdir: Path) -> dict:
    """Train one completion design with the pipeline's code and score it on the test split."""
    params = load_params()
    section = params.completion.model_copy(
        update={
            "base_width": model_args["base_width"],
            "depth": model_args["depth"],
            "separable": model_args["separable"],
            "epochs": data.epochs,
        }
    )
    model_path = workdir / f"completion_{len(os.listdir(workdir))}.pt"
    train_completion_unet(
        data.prepared,
        data.gen0,
        data.target,
        model_path,
        config=completion_config(params.model_copy(update={"completion": section})),
        section=section,
        params={"completion": section.plain(), "train": params.train.plain()},
    )
    # timing_frames=1: the speed that counts is measured at 480x320 by this module
    metrics = score_completion(
        data.prepared, data.gen0, data.target, model_path, data.loop_model, timing_frames=1
    )
    torch.set_num_threads(TORCH_THREADS)  # training may leave another thread count
    return {key: metrics[key] for key in SCORED_KEYS if key in metrics}


def tradeoff(
    runs: int = RUNS, data: TrainingData | None = None, size: tuple[int, int] = (WIDTH, HEIGHT)
) -> list[dict]:
    """Params, ms/frame (batch 1) and, with ``data``, accuracy of each completion design.

    All designs are timed together first (round-robin), then each is trained and scored.
    """
    frames = random_frames(1, size=size)
    use_rgb = load_params().completion.use_rgb
    designs = [
        {
            "in_channels": input_channels("completion", use_rgb),
            "base_width": base_width,
            "depth": depth,
            "separable": separable,
        }
        for base_width, depth, separable in TRADEOFF_DESIGNS
    ]
    results = []
    with tempfile.TemporaryDirectory() as workdir:
        rows = [
            network_rows(
                design_name(model_args),
                random_model(COMPLETION_KIND, model_args, size=size),
                frames,
                Path(workdir),
                ("eager channels_last", "onnxruntime"),
                (1,),
                COMPLETION_TARGET_MS,
            )
            for model_args in designs
        ]
        measure([row for pair in rows for row in pair], runs)
        for model_args, (eager, onnx_row) in zip(designs, rows, strict=True):
            result = {
                "design": design_name(model_args),
                "params": eager.params,
                "eager_ms": eager.ms_per_frame[1],
                "ort_ms": onnx_row.ms_per_frame[1],
                "eager_min_ms": eager.min_ms_per_frame[1],
                "ort_min_ms": onnx_row.min_ms_per_frame[1],
            }
            if data is not None:
                result |= train_and_score(data, model_args, Path(workdir))
            results.append(result)
    if data is not None:
        reference = cast(float, results[0]["accuracy"])  # set by train_and_score
        for result in results:
            result["accuracy_loss"] = reference - cast(float, result["accuracy"])
    return results


def format_tradeoff(results: list[dict]) -> str:
    """The trade-off table: median ms per frame at batch 1 (fastest run in brackets)."""
    trained = "accuracy" in results[0]
    title = f"{'design':<28} {'params':>9} {'eager ms (min)':>16} {'ORT ms (min)':>16}"
    if trained:
        title += f" {'accuracy':>9} {'loss':>6} {'measured acc':>12} {'hole MAE px':>11}"
    lines = [title]
    for r in results:
        eager = f"{r['eager_ms']:.1f} ({r['eager_min_ms']:.1f})"
        ort_ms = f"{r['ort_ms']:.1f} ({r['ort_min_ms']:.1f})"
        line = f"{r['design']:<28} {r['params']:>9,} {eager:>16} {ort_ms:>16}"
        if trained:
            line += (
                f" {r['accuracy']:>9.2f} {r['accuracy_loss']:>6.2f}"
                f" {r.get('measured_accuracy', float('nan')):>12.2f}"
                f" {r.get('hole_mae_px', float('nan')):>11.2f}"
            )
        lines.append(line)
    lines.append(
        f"target: ORT <= {COMPLETION_TARGET_MS:g} ms/frame"
        + (f", accuracy loss <= {ACCURACY_BUDGET} vs {results[0]['design']}" if trained else "")
    )
    return "\n".join(lines)


def add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """The training inputs of the trade-off (all of them, or it times the designs only)."""
    parser.add_argument("--prepared", type=Path)
    parser.add_argument("--gen0", type=Path)
    parser.add_argument("--target", type=Path, help="generation K the designs learn")
    parser.add_argument("--loop-model", type=Path, help="loop model K (score_completion)")
    parser.add_argument("--train-epochs", type=int, default=3)


def training_inputs(args: argparse.Namespace) -> list[Path | None]:
    """The inputs an ``--out`` file must not be, hold or lie in."""
    return [args.prepared, args.gen0, args.target, args.loop_model]


def training_data(args: argparse.Namespace) -> TrainingData | None:
    """The trade-off's training inputs when all were given and exist; None for speed only."""
    paths = [args.prepared, args.gen0, args.target]
    if any(path is None for path in paths):
        return None
    missing = [path for path in paths if not path.exists()]
    if missing:
        print(f"bench: {', '.join(map(str, missing))} absent: speed-only trade-off table")
        return None
    if args.loop_model is None or not args.loop_model.is_file():
        raise DepthloopError(
            f"{args.loop_model}: training the trade-off designs scores them with score_completion, "
            "which needs the loop model K (--loop-model models/unet_K.pt)"
        )
    return TrainingData(args.prepared, args.gen0, args.target, args.loop_model, args.train_epochs)


def tradeoff_report(args: argparse.Namespace, size: tuple[int, int]) -> dict:
    """The trade-off measured (and trained, given the data), printed, as ``{"tradeoff": ...}``."""
    results = tradeoff(args.runs, training_data(args), size)
    print(format_tradeoff(results))
    return {"tradeoff": results}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--runs", type=int, default=RUNS, help="timed runs per row")
    add_training_arguments(parser)
    add_size_argument(parser, (WIDTH, HEIGHT))
    args = parser.parse_args()
    size = checked_size(parser, args.size)
    if args.out is not None:  # refused now, not after minutes of timing
        check_stage_outputs(training_inputs(args), files=[(args.out, ".json")])
    torch.set_num_threads(TORCH_THREADS)
    setup = header(args.runs, size)
    print(setup)
    report = tradeoff_report(args, size)
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"setup": setup, "end": load_average(), "runs": args.runs} | report)


if __name__ == "__main__":
    run_stage("bench", main)
