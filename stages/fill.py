"""``fill@k``: generation k = measured where generation 0 is valid, prediction k elsewhere.

Algorithm 1 of the paper, vectorised. Also scores iteration k on the held-out test frames
(``metrics/iter_{k}.json``: the paper's Table 2 row plus the honest numbers) and draws panels.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stages.cityscapes import (
    Camera,
    Frame,
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
    write_png,
)
from stages.errors import run_stage
from stages.metrics import FrameInputs, score_frame, summarise
from stages.outputs import atomic_dir, write_json
from stages.panels import colour_range, panel
from stages.params import load_params
from stages.sharding import run_sharded

SCORED_SPLIT = "test"  # metrics are computed on held-out frames only


def fill_holes(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Algorithm 1 on uint16 codes: keep every measured pixel bit-exact, take holes from the
    prediction (a predicted 0 stays a hole)."""
    if measured.shape != predicted.shape:
        raise ValueError(f"measured {measured.shape} and predicted {predicted.shape} differ")
    return np.where(measured > 0, measured, predicted)


def score_inputs(
    prepared: Path,
    frame: Frame,
    *,
    target: np.ndarray,
    predicted: np.ndarray,
    measured: np.ndarray,
    filled: np.ndarray,
) -> FrameInputs:
    """Everything ``score_frame`` needs for one frame, from uint16 codes and the prepared tree."""
    target_d, _ = decode_disparity(target)
    predicted_d, _ = decode_disparity(predicted)
    measured_d, measured_valid = decode_disparity(measured)
    filled_d, filled_valid = decode_disparity(filled)
    gt_path = frame_path(prepared, "disparity_gt", frame)
    gt_d, gt_valid = decode_disparity(read_disparity(gt_path)) if gt_path.exists() else (None, None)
    return FrameInputs(
        target=target_d,
        predicted=predicted_d,
        measured=measured_d,
        measured_valid=measured_valid,
        filled=filled_d,
        filled_valid=filled_valid,
        camera=Camera.from_json(frame_path(prepared, "camera", frame)),
        ground_truth=gt_d,
        ground_truth_valid=gt_valid,
    )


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


def fill(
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


def write_panels(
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--prediction", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation k-1")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True)
    parser.add_argument("--panels", type=Path, required=True)
    args = parser.parse_args()
    params = load_params()
    metrics = fill(
        args.gen0,
        args.prediction,
        args.target,
        args.prepared,
        args.out,
        workers=params["predict"]["workers"],
    )
    write_json(args.metrics, {"k": args.k} | metrics)
    frames = read_frame_index(args.prepared / "frames.csv")
    write_panels(
        args.panels,
        frames,
        args.prepared,
        args.gen0,
        args.prediction,
        args.out,
        params["prepare"]["panels"],
    )
    print(f"fill@{args.k}: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()))


if __name__ == "__main__":
    run_stage("fill", main)
