"""Stage ``prepare``: a Cityscapes root -> model-resolution RGB, cameras, generation 0, truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.cityscapes import TREE_ENTRIES
from depthloop.io.guards import check_stage_outputs
from depthloop.io.panels import PANEL_ENTRIES
from depthloop.params import load_params
from depthloop.pipeline.prepare import prepare


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--synthetic", type=Path, required=True, help="the embedded dataset root")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--panels", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True)
    args = parser.parse_args()
    params = load_params()
    data, section = params.data, params.prepare
    root = args.synthetic if data.source == "synthetic" else Path(data.root)
    check_stage_outputs(
        [root],
        folders=[
            (args.prepared, TREE_ENTRIES),
            (args.gen0, TREE_ENTRIES),
            (args.panels, PANEL_ENTRIES),
        ],
        files=[(args.metrics, ".json")],
    )
    metrics = prepare(
        root,
        args.prepared,
        args.gen0,
        args.panels,
        splits=data.splits,
        width=section.width,
        height=section.height,
        resize=section.resize,
        panels=section.panels,
    )
    write_json(args.metrics, metrics)
    print(json.dumps(metrics))


if __name__ == "__main__":
    run_stage("prepare", main)
