"""Run every speed benchmark of ``tools/`` in one run and write ``metrics/bench.json``.

In order: the 480x320 table (``tools.network_speed``: the paper's per-pixel loop, the fills,
predict+fill, the completion network and the guided filler in torch eager and ONNX Runtime;
``guided_ms``, ``completion_ms``, ``predict_fill_ms``, ``nearest_ms`` and ``rows``); the
2048x1024 tree through ``depthloop fill`` (``tools.native``: the I/O floor
``io_floor_native_s_per_frame``, then ``<method>_native_s_per_frame``, ``_startup_s``,
``_peak_rss_mb`` and ``_floor_ratio`` per method, ``guided_native_pieces_ms``, ``cluster_*``);
and the PNG writer's settings (``tools.png_levels``: ``png_levels``). Each of them runs alone
too (``python -m tools.<name> --help``). ``--tradeoff`` runs the completion designs'
trade-off (``tools.tradeoff``) instead.

    python -m tools.speed [--out metrics/bench.json]
    python -m tools.speed --tradeoff [--prepared data/prepared --gen0 data/gen_0
        --target data/gen_5 --loop-model models/unet_5.pt --train-epochs 3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.guards import check_stage_outputs
from tools import native, png_levels
from tools.bench_common import RUNS, TORCH_THREADS, add_size_argument, header, load_average
from tools.bench_networks import HEIGHT, WIDTH, checked_size
from tools.network_speed import network_report
from tools.tradeoff import add_training_arguments, tradeoff_report, training_inputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--runs", type=int, default=RUNS, help="timed runs per row")
    parser.add_argument("--tradeoff", action="store_true", help="time completion designs")
    add_training_arguments(parser)
    parser.add_argument(
        "--native-frames",
        type=int,
        default=native.NATIVE_FRAMES,
        help=f"frames of the native-size tree filled through depthloop fill (default "
        f"{native.NATIVE_FRAMES}; 0 skips it)",
    )
    parser.add_argument(
        "--native-rounds",
        type=int,
        default=native.NATIVE_ROUNDS,
        help="fills of the native-size tree per method (the median is reported)",
    )
    parser.add_argument(
        "--skip-cluster", action="store_true", help="skip the local Dask cluster rows"
    )
    add_size_argument(parser, native.NATIVE_SIZE, "--native-size", "size of the native-size tree")
    parser.add_argument(
        "--png-frames",
        type=int,
        default=png_levels.FRAMES,
        help=f"filled maps the PNG settings are timed on (default {png_levels.FRAMES}; 0 skips "
        "them); at the native size",
    )
    parser.add_argument(
        "--png-runs", type=int, default=png_levels.RUNS, help="timed runs per PNG setting"
    )
    add_size_argument(parser, (WIDTH, HEIGHT))
    args = parser.parse_args()
    size = checked_size(parser, args.size)
    if args.out is not None:  # refused now, not after minutes of timing
        check_stage_outputs(training_inputs(args), files=[(args.out, ".json")])
    torch.set_num_threads(TORCH_THREADS)
    setup = header(args.runs, size)
    print(setup)
    if args.tradeoff:
        report = tradeoff_report(args, size)
    else:
        report = network_report(args.runs, size)
        native_size = (args.native_size[0], args.native_size[1])
        if args.native_frames:
            cluster = not args.skip_cluster
            rows = native.native_report(
                args.native_frames, native_size, cluster, args.native_rounds
            )
            print(native.format_native(rows))
            report |= rows
        if args.png_frames:
            report |= png_levels.png_report(args.png_frames, native_size, args.png_runs)
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"setup": setup, "end": load_average(), "runs": args.runs} | report)


if __name__ == "__main__":
    run_stage("bench", main)
