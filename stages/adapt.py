"""Stage ``adapt@name``: the committed guided filler adapted on a test tree's own measured
pixels and views (``adapt.trees``), never its ground truth; the evaluate stages score it as
``guided_adapted`` on that tree's holes."""

from __future__ import annotations

import argparse
from pathlib import Path

from depthloop.errors import run_stage
from depthloop.io.cityscapes import read_frame_index
from depthloop.io.outputs import check_stage_outputs
from depthloop.params import load_params
from depthloop.pipeline.adapt import AdaptConfig, adapt_filler
from depthloop.stereo.holes import has_right_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tree", type=Path, required=True, help="Cityscapes tree to adapt on")
    parser.add_argument("--start", type=Path, required=True, help="guided checkpoint to start from")
    parser.add_argument("--model", type=Path, required=True, help="adapted checkpoint to write")
    parser.add_argument("--log", type=Path, required=True, help="per-epoch log (TSV)")
    args = parser.parse_args()
    check_stage_outputs([args.tree, args.start], files=[(args.model, ".pt"), (args.log, ".tsv")])
    params = load_params()
    section = params.adapt
    config = AdaptConfig(
        epochs=section.epochs,
        steps_per_epoch=section.steps_per_epoch,
        batch_size=section.batch_size,
        lr=section.lr,
        seed=section.seed,
        device=params.train.device,
        num_workers=params.train.num_workers,
    )
    log = adapt_filler(
        args.tree,
        read_frame_index(args.tree / "frames.csv"),
        args.model,
        from_checkpoint=args.start,
        config=config,
        right_views=has_right_views(args.tree),
        params={"adapt_stage": section.plain()},
        log_path=args.log,
        description=f"adapt {args.tree}",
    )
    best = min(log, key=lambda row: row["val_loss"])
    print(f"adapt {args.tree}: epoch {best['epoch']}, hidden MAE {best['val_hole_mae_px']:.4g} px")


if __name__ == "__main__":
    run_stage("adapt", main)
