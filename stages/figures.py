"""Stage ``figures``: the paper's Figure 11 (training curves of every iteration) as a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.evaluation.figures import write_training_figure
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--logs", required=True, help="path of iteration k's training log, with {k} for k"
    )
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    ks = load_params().loop.ks
    logs = {k: Path(args.logs.format(k=k)) for k in ks}
    check_stage_outputs(logs.values(), files=[(args.out, ".png")])
    write_training_figure(logs, args.out)
    print(f"figures: {args.out} (iterations {ks[0]}..{ks[-1]})")


if __name__ == "__main__":
    run_stage("figures", main)
