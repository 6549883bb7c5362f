"""Render the domain-randomised stereo set as a Cityscapes tree (stage ``synthesize_randomised``).

Each frame is a FlyingThings3D-like random scene (``depthloop.data.synthetic.randomised``) with
its own focal length and baseline, written like the street sets: left/right RGB, the disparity
StereoSGBM measures (searching the smallest multiple of 16 above the frame's largest true
disparity, so its left-border band is as wide as a real rig's), the exact disparity
(``disparity_gt/``), the frame's own camera JSON, and ``frames.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from depthloop.data.synthetic.randomised import (
    RandomisedRanges,
    render_randomised_frame,
    search_range,
)
from depthloop.errors import DepthloopError
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import Frame, write_frame_index
from depthloop.params import PARAMS_FILE
from depthloop.pipeline.synthesize import (
    planned_frames,
    run_jobs,
    summarise,
    write_stereo_frame,
)
from depthloop.stereo.matcher import measure_disparity

CITY_PREFIX = "rnd"  # city names rndtrain00, ...: never mistaken for the street sets' syn*


@dataclass(frozen=True)
class _Job:
    out_root: Path
    frame: Frame
    seed: int
    width: int
    height: int
    ranges: RandomisedRanges
    search_margin_px: float
    block_size: int


def _check(width: int, height: int, ranges: RandomisedRanges, margin: float, block: int) -> None:
    for name in ("fx_px", "baseline_m", "nearest_disparity_px", "background_disparity_px"):
        low, high = getattr(ranges, name)
        if not 0 < low <= high:
            raise DepthloopError(
                f"{PARAMS_FILE}: randomised.{name} must be [low, high] with 0 < low <= high, "
                f"found [{low}, {high}]"
            )
    low, high = ranges.objects
    if not 1 <= low <= high:
        raise DepthloopError(
            f"{PARAMS_FILE}: randomised.objects must be [low, high] with 1 <= low <= high, "
            f"found [{low}, {high}]"
        )
    if not 0 <= ranges.plain_probability <= 1:
        raise DepthloopError(
            f"{PARAMS_FILE}: randomised.plain_probability must lie in [0, 1], "
            f"found {ranges.plain_probability}"
        )
    widest = ranges.nearest_disparity_px[1] + margin
    if widest >= width - 16:
        raise DepthloopError(
            f"{PARAMS_FILE}: randomised.nearest_disparity_px ends at "
            f"{ranges.nearest_disparity_px[1]} px; with the search margin the SGBM range must stay "
            f"well below randomised.width ({width}): lower it or widen the frames"
        )
    if block % 2 == 0 or not 3 <= block <= min(width, height) // 4:
        raise DepthloopError(
            f"{PARAMS_FILE}: randomised.block_size must be odd, at least 3 and at most a quarter "
            f"of the image height, found {block}"
        )


def _render(job: _Job) -> dict:
    """Render, measure (with the frame's own search range) and write one frame."""
    rendered = render_randomised_frame(job.seed, job.width, job.height, job.ranges)
    stereo = rendered.stereo
    max_disparity = search_range(stereo.disparity_gt, job.search_margin_px)
    disparity, valid = measure_disparity(stereo.left, stereo.right, max_disparity, job.block_size)
    return write_stereo_frame(job.out_root, job.frame, stereo, disparity, valid, rendered.camera)


def synthesize_randomised(
    out_root: Path,
    splits: dict[str, int],
    width: int,
    height: int,
    seed: int,
    ranges: RandomisedRanges,
    search_margin_px: float,
    block_size: int,
    workers: int = 1,
) -> dict:
    """Write the randomised Cityscapes tree under ``out_root`` (atomically); return a summary.

    The summary is ``synthesize``'s (frames, invalid_fraction, sgbm_mae_px, sgbm_bad1_fraction).
    Output bytes do not depend on ``workers``.
    """
    _check(width, height, ranges, search_margin_px, block_size)
    with atomic_dir(out_root) as tmp:
        jobs = [
            _Job(tmp, frame, scene_seed, width, height, ranges, search_margin_px, block_size)
            for frame, scene_seed in planned_frames(splits, seed, CITY_PREFIX)
        ]
        counts = run_jobs(_render, jobs, workers, "synthesize_randomised")
        write_frame_index(tmp / "frames.csv", [job.frame for job in jobs])
    return summarise(counts)
