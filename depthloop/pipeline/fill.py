"""``fill@k`` of the paper's loop (Algorithm 1): generation k from generation 0 and prediction k.

Measured where generation 0 is valid, prediction k elsewhere. ``fill_generation`` also scores
round k on the held-out test frames: the paper's Table 2 row plus the honest numbers.
"""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from depthloop.evaluation.metrics import score_frame, summarise
from depthloop.fill.algorithm1 import fill_holes
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import (
    Frame,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
    write_png,
)
from depthloop.io.panels import colour_range, panel
from depthloop.pipeline.scoring import SCORED_SPLIT, score_inputs
from depthloop.pipeline.sharding import run_sharded


def _fill_shard(
    frames: list[Frame], gen0: Path, prediction: Path, target: Path, prepared: Path, out: Path
) -> list[dict]:
    rows = []
    for frame in tqdm(frames, desc="fill"):
        measured = read_disparity(frame_path(gen0, "disparity", frame))
        predicted = read_disparity(frame_path(prediction, "disparity", frame))
        filled = fill_holes(measured, predicted)
        write_png(frame_path(out, "disparity", frame), filled)
        if frame.split == SCORED_SPLIT:
            previous = read_disparity(frame_path(target, "disparity", frame))
            inputs = score_inputs(
                prepared,
                frame,
                target=previous,
                predicted=predicted,
                measured=measured,
                filled=filled,
            )
            rows.append(score_frame(inputs))
    return rows


def fill_generation(
    gen0: Path, prediction: Path, target: Path, prepared: Path, out: Path, *, workers: int = 1
) -> dict:
    """Write generation k to ``out``; return the test-split metrics of the iteration.

    ``target`` is generation k-1, what prediction k was trained to reproduce (Eq. 3's P).
    """
    frames = read_frame_index(prepared / "frames.csv")
    with atomic_dir(out) as tmp:
        shards = run_sharded(_fill_shard, frames, workers, gen0, prediction, target, prepared, tmp)
    rows = [row for shard_rows in shards for row in shard_rows]
    return summarise(rows) | {"frames": len(rows)}


def write_fill_panels(
    panels_dir: Path,
    frames: list[Frame],
    prepared: Path,
    gen0: Path,
    prediction: Path,
    filled: Path,
    count: int,
) -> None:
    """RGB | measured | prediction | filled (| ground truth) for the first test frames."""
    with atomic_dir(panels_dir) as tmp:
        for frame in [f for f in frames if f.split == SCORED_SPLIT][:count]:
            measured = read_disparity(frame_path(gen0, "disparity", frame))
            maps = {
                "measured": measured,
                "prediction": read_disparity(frame_path(prediction, "disparity", frame)),
                "filled": read_disparity(frame_path(filled, "disparity", frame)),
            }
            gt_path = frame_path(prepared, "disparity_gt", frame)
            if gt_path.exists():
                maps["ground truth"] = read_disparity(gt_path)
            rgb = read_rgb(frame_path(prepared, "leftImg8bit", frame))
            write_png(tmp / f"{frame.stem}.png", panel(rgb, maps, colour_range(measured)))
