"""Time hole filling on CPU at 480x320: the paper's per-pixel loop, the vectorised fill, the
nearest fill, predict+fill, the completion network and the guided filler (its input
preparation included), in torch eager and ONNX Runtime, batch 1 and 8, in one run. ``--out``
writes the rows and the batch-1 summary (``guided_ms``, ``completion_ms``,
``predict_fill_ms``, ``nearest_ms``; ONNX Runtime for the networks).

    python -m tools.network_speed [--runs 20] [--size 480 320] [--out network_speed.json]
"""

from __future__ import annotations

import argparse
import functools
import tempfile
from pathlib import Path

import numpy as np
import torch

from depthloop.errors import run_stage
from depthloop.fill.algorithm1 import fill_holes
from depthloop.fill.classical import fill_nearest
from depthloop.io.atomic import write_json
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.io.guards import check_stage_outputs
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND
from depthloop.params import load_params
from tools.bench_common import (
    RUNS,
    TORCH_THREADS,
    Row,
    add_size_argument,
    format_rows,
    header,
    load_average,
    measure,
)
from tools.bench_networks import (
    COMPLETION_TARGET_MS,
    GUIDED_TARGET_MS,
    HEIGHT,
    SEED,
    WIDTH,
    checked_size,
    design_name,
    designs_from_params,
    network_rows,
    random_frames,
    random_model,
)

BATCHES = (1, 8)
NEAREST_ROW = "fill: nearest (classical)"
GUIDED_ROW = "guided filler"
PREDICT_FILL_TARGET_MS = 50.0
PAPER_LOOP = {"in_channels": 3, "base_width": 16, "depth": 4, "separable": False}


def fill_loop(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Algorithm 1 as the paper writes it: visit every pixel, take the prediction at holes.

    The reference the vectorised ``depthloop.fill.algorithm1.fill_holes`` is timed against; nothing
    else uses it.
    """
    height, width = measured.shape
    filled = measured.copy()
    for y in range(height):
        for x in range(width):
            if measured[y, x] == 0:
                filled[y, x] = predicted[y, x]
    return filled


def nearest_fill(frames: list) -> list[np.ndarray]:
    """The nearest-neighbour baseline on codes, per frame."""
    return [encode_disparity(fill_nearest(*decode_disparity(measured))) for measured, _ in frames]


def benchmark(runs: int = RUNS, size: tuple[int, int] = (WIDTH, HEIGHT)) -> list[Row]:
    """Every row of the main table at ``size`` (width, height), measured in this one process."""
    frames = random_frames(max(BATCHES), size=size)
    measured, _ = frames[0]
    predicted = encode_disparity(np.random.default_rng(SEED + 1).uniform(1, 64, measured.shape))
    if not np.array_equal(fill_loop(measured, predicted), fill_holes(measured, predicted)):
        raise AssertionError("fill_loop and fill_holes disagree")  # the reference must be exact
    rows = [
        Row(
            "fill: per-pixel loop (Algorithm 1)",
            "python",
            {1: functools.partial(fill_loop, measured, predicted)},
        ),
        Row(
            "fill: fill_holes (vectorised)",
            "numpy",
            {1: functools.partial(fill_holes, measured, predicted)},
        ),
        Row(
            NEAREST_ROW,
            "scipy",
            {batch: functools.partial(nearest_fill, frames[:batch]) for batch in BATCHES},
        ),
    ]
    loop_args, completion_args, guided_args = designs_from_params()
    # the pipeline's loop model, and the paper's base-16 one when params.yaml picks another
    loop_designs = [loop_args] + [PAPER_LOOP] * (loop_args != PAPER_LOOP)
    completion = random_model(COMPLETION_KIND, completion_args, size=size)
    design = design_name(completion_args)
    with tempfile.TemporaryDirectory() as workdir:
        for args in loop_designs:
            rows += network_rows(
                f"predict+fill: loop U-Net {design_name(args)}",
                random_model(LOOP_KIND, args, size=size),
                frames,
                Path(workdir),
                ("eager channels_last", "onnxruntime"),
                BATCHES,
                PREDICT_FILL_TARGET_MS,
            )
        rows += network_rows(
            f"completion U-Net {design}",
            completion,
            frames,
            Path(workdir),
            ("eager contiguous", "eager channels_last", "onnxruntime"),
            BATCHES,
            COMPLETION_TARGET_MS,
        )
        rows += network_rows(
            f"{GUIDED_ROW} {design_name(guided_args)}",
            random_model(
                GUIDED_KIND,
                guided_args,
                extra={"residual_fraction": load_params().guided.residual_fraction},
                size=size,
            ),
            frames,
            Path(workdir),
            ("eager channels_last", "onnxruntime"),
            BATCHES,
            GUIDED_TARGET_MS,
        )
        measure(rows, runs)
    return rows


def summary(rows: list[Row]) -> dict[str, float]:
    """Batch-1 medians of the rows the speed targets are about (ONNX Runtime for networks)."""

    def batch_1(prefix: str, backend: str) -> float:
        row = next(r for r in rows if r.method.startswith(prefix) and r.backend == backend)
        return row.ms_per_frame[1]

    return {
        "guided_ms": batch_1(GUIDED_ROW, "onnxruntime"),
        "completion_ms": batch_1("completion U-Net", "onnxruntime"),
        "predict_fill_ms": batch_1("predict+fill", "onnxruntime"),
        "nearest_ms": batch_1(NEAREST_ROW, "scipy"),
    }


def network_report(runs: int = RUNS, size: tuple[int, int] = (WIDTH, HEIGHT)) -> dict:
    """The main table measured (printed as it is) and its report: the summary and the rows."""
    rows = benchmark(runs, size)
    print(format_rows(rows, BATCHES))
    return summary(rows) | {"rows": [row.as_dict() for row in rows]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--runs", type=int, default=RUNS, help="timed runs per row")
    add_size_argument(parser, (WIDTH, HEIGHT))
    args = parser.parse_args()
    size = checked_size(parser, args.size)
    if args.out is not None:  # refused now, not after minutes of timing
        check_stage_outputs([], files=[(args.out, ".json")])
    torch.set_num_threads(TORCH_THREADS)
    setup = header(args.runs, size)
    print(setup)
    report = network_report(args.runs, size)
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"setup": setup, "end": load_average(), "runs": args.runs} | report)


if __name__ == "__main__":
    run_stage("bench", main)
