"""Stage ``fill@k``: generation k = measured where generation 0 is valid, prediction k elsewhere.

Also scores iteration k on the test frames (``--scores``: every score; ``--metrics``: its row of
Table 2, which plain ``dvc metrics show`` prints) and draws panels.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.cityscapes import TREE_ENTRIES, read_frame_index
from depthloop.io.guards import check_stage_outputs
from depthloop.io.panels import PANEL_ENTRIES
from depthloop.params import load_params
from depthloop.pipeline.fill import fill_generation, write_fill_panels
from depthloop.pipeline.scoring import table_row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--prediction", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation k-1")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True, help="JSON: the Table 2 row")
    parser.add_argument("--scores", type=Path, required=True, help="JSON: every score")
    parser.add_argument("--panels", type=Path, required=True)
    args = parser.parse_args()
    check_stage_outputs(
        [args.gen0, args.prediction, args.target, args.prepared],
        folders=[(args.out, TREE_ENTRIES), (args.panels, PANEL_ENTRIES)],
        files=[(args.metrics, ".json"), (args.scores, ".json")],
    )
    params = load_params()
    metrics = fill_generation(
        args.gen0,
        args.prediction,
        args.target,
        args.prepared,
        args.out,
        workers=params.predict.workers,
    )
    write_json(args.scores, {"k": args.k} | metrics)
    write_json(args.metrics, table_row(metrics))
    write_fill_panels(
        args.panels,
        read_frame_index(args.prepared / "frames.csv"),
        args.prepared,
        args.gen0,
        args.prediction,
        args.out,
        params.prepare.panels,
    )
    print(f"fill@{args.k}: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()))


if __name__ == "__main__":
    run_stage("fill", main)
