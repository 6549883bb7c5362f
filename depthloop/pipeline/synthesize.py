"""Render the embedded stereo dataset as a Cityscapes tree (stage ``synthesize``).

Each frame is a procedural street scene (``depthloop.data.synthetic.render``): left/right RGB, the
disparity StereoSGBM measures on the pair (holes are its own failures, plus the ego hood), the exact
disparity from the geometry (``disparity_gt/``, same encoding) and a camera JSON.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from depthloop.data.synthetic.render import StereoFrame, render_stereo_frame
from depthloop.data.synthetic.shading import ego_vehicle_mask
from depthloop.errors import DepthloopError
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    encode_disparity,
    frame_path,
    write_frame_index,
    write_png,
)
from depthloop.params import PARAMS_FILE
from depthloop.stereo.matcher import measure_disparity

FRAMES_PER_CITY = 25  # a few cities per split, several frames each
CITYSCAPES_FRAME_NUMBER = 19  # Cityscapes names its annotated frame ``*_000019``
BAD_PIXEL_PX = 1.0  # "bad-1px": measured value more than this from the ground truth
# What the stage writes instead of rendering when data.source names a real Cityscapes tree.
PLACEHOLDER_FILE = "NOT_RENDERED.txt"


@dataclass(frozen=True)
class _Job:
    """Everything a worker needs to render and write one frame."""

    out_root: Path
    frame: Frame
    seed: int
    width: int
    height: int
    camera: Camera
    max_disparity: int
    block_size: int


def city_name(split: str, index: int, prefix: str = "syn") -> str:
    """Synthetic city name: disjoint between splits, so test streets are never seen in training."""
    return f"{prefix}{split}{index:02d}"


def frame_seed(seed: int, split: str, index: int) -> int:
    """Scene seed of one frame from the base seed, the split name and the frame's index."""
    sequence = np.random.SeedSequence([seed, zlib.crc32(split.encode()), index])
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def planned_frames(
    splits: dict[str, int], seed: int, prefix: str = "syn"
) -> list[tuple[Frame, int]]:
    """Every frame of a rendered tree with its scene seed, split by split, FRAMES_PER_CITY a
    city, named as Cityscapes names its annotated frames."""
    return [
        (
            Frame(
                split,
                city_name(split, k // FRAMES_PER_CITY, prefix),
                k % FRAMES_PER_CITY,
                CITYSCAPES_FRAME_NUMBER,
            ),
            frame_seed(seed, split, k),
        )
        for split, count in splits.items()
        for k in range(count)
    ]


def _check(width: int, height: int, max_disparity: int, block_size: int) -> None:
    if max_disparity % 16 or max_disparity <= 0:
        raise DepthloopError(
            f"{PARAMS_FILE}: synthesize.max_disparity must be a positive multiple of 16 "
            f"(StereoSGBM), found {max_disparity}"
        )
    if max_disparity >= width:
        raise DepthloopError(
            f"{PARAMS_FILE}: synthesize.max_disparity ({max_disparity}) must be smaller than "
            f"synthesize.width ({width})"
        )
    if block_size % 2 == 0 or not 3 <= block_size <= min(width, height) // 4:
        raise DepthloopError(
            f"{PARAMS_FILE}: synthesize.block_size must be odd, at least 3 and at most a quarter "
            f"of the image height, found {block_size}"
        )


def write_stereo_frame(
    root: Path, frame: Frame, stereo: StereoFrame, disparity, valid, camera: Camera
) -> dict:
    """Write one frame's views, measured and exact disparity and camera; return pixel counts."""
    write_png(frame_path(root, "leftImg8bit", frame), stereo.left)
    write_png(frame_path(root, "rightImg8bit", frame), stereo.right)
    write_png(frame_path(root, "disparity", frame), encode_disparity(disparity, valid))
    write_png(
        frame_path(root, "disparity_gt", frame),
        encode_disparity(stereo.disparity_gt, stereo.gt_valid),
    )
    camera_path = frame_path(root, "camera", frame)
    camera_path.parent.mkdir(parents=True, exist_ok=True)
    camera_path.write_text(json.dumps(camera.to_dict(), indent=2) + "\n")
    scored = valid & stereo.gt_valid
    error = np.abs(disparity - stereo.disparity_gt)[scored]
    return {
        "pixels": valid.size,
        "invalid": int((~valid).sum()),
        "scored": int(scored.sum()),
        "abs_error": float(error.sum()),
        "bad": int((error > BAD_PIXEL_PX).sum()),
    }


def _render(job: _Job) -> dict:
    """Render, measure and write one frame; return its pixel counts for the summary."""
    stereo = render_stereo_frame(job.seed, job.width, job.height, job.camera)
    disparity, valid = measure_disparity(
        stereo.left, stereo.right, job.max_disparity, job.block_size
    )
    valid = valid & ~ego_vehicle_mask(job.width, job.height)  # Cityscapes masks the ego car too
    return write_stereo_frame(job.out_root, job.frame, stereo, disparity, valid, job.camera)


def _init_worker() -> None:
    cv2.setNumThreads(1)  # one process per core: no nested OpenCV threads


def run_jobs(render, jobs: list, workers: int, desc: str) -> list[dict]:
    """``render`` each job, in order, in ``workers`` processes; the results in job order."""
    progress = dict(total=len(jobs), desc=desc, unit="frame")
    if workers == 1:
        return [render(job) for job in tqdm(jobs, **progress)]
    # spawn, not fork: a forked child can deadlock in OpenCV's thread pool
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=_init_worker) as pool:
        return list(tqdm(pool.imap(render, jobs), **progress))


def summarise(counts: list[dict]) -> dict:
    """Frames, mean measured-hole fraction, SGBM MAE and bad-1px share from per-frame counts."""
    scored = sum(c["scored"] for c in counts)
    return {
        "frames": len(counts),
        "invalid_fraction": float(np.mean([c["invalid"] / c["pixels"] for c in counts])),
        "sgbm_mae_px": sum(c["abs_error"] for c in counts) / scored if scored else math.nan,
        "sgbm_bad1_fraction": sum(c["bad"] for c in counts) / scored if scored else math.nan,
    }


def write_placeholder(out_root: Path, source: str) -> None:
    """Write ``out_root`` as one small note instead of the embedded dataset (atomically).

    With a real ``data.source`` nobody reads the rendered frames, so they are not rendered; the
    note depends on ``source`` only, so DVC sees the same output however often it is written.
    """
    with atomic_dir(out_root) as tmp:
        (tmp / PLACEHOLDER_FILE).write_text(
            f"data.source is {source}: the embedded dataset is not rendered and prepare reads "
            "data.root. Set data.source to synthetic to render it here.\n"
        )


def synthesize(
    out_root: Path,
    splits: dict[str, int],
    width: int,
    height: int,
    seed: int,
    baseline_m: float,
    fx_px: float,
    max_disparity: int,
    block_size: int,
    workers: int = 1,
) -> dict:
    """Write the synthetic Cityscapes tree under ``out_root`` (atomically); return a summary.

    The summary holds ``frames``, ``invalid_fraction`` (mean over frames of measured holes),
    ``sgbm_mae_px`` and ``sgbm_bad1_fraction`` (measured vs exact disparity where both exist).
    Output bytes do not depend on ``workers``.
    """
    _check(width, height, max_disparity, block_size)
    camera = Camera(baseline_m, fx_px, fx_px, width / 2, height / 2)
    with atomic_dir(out_root) as tmp:
        jobs = [
            _Job(tmp, frame, scene_seed, width, height, camera, max_disparity, block_size)
            for frame, scene_seed in planned_frames(splits, seed)
        ]
        counts = run_jobs(_render, jobs, workers, "synthesize")
        # the frame index prepare writes too: the tree can be scored as it is, at native size
        write_frame_index(tmp / "frames.csv", [job.frame for job in jobs])
    return summarise(counts)
