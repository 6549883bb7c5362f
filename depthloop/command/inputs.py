"""What every ``depthloop`` command checks before any work, and how it writes its frames.

An INPUT is a regular file or a tree depthloop reads (``check_input``); a tree becomes its jobs
(``input_jobs``, or a ``--shard`` of them); an output beside the main one (confidence, depth,
the matcher's map) is neither it nor inside it (``check_apart``); a frame's depth needs its
calibration (``check_calibrations``). ``write_frames`` writes the jobs here or on a Dask
cluster, atomically: complete or not at all. A bad input raises ``DepthloopError`` naming the
file, the problem and the fix; the command prints it as ``depthloop: error: ...`` and exits 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from depthloop.command.arguments import (
    DEVICES,
    check_choice,
    check_splits,
)
from depthloop.command.cluster import (
    WorkerTask,
    write_jobs_on_cluster,
)
from depthloop.command.frame_jobs import (
    DEPTH_SUFFIXES,
    FrameFunction,
    Job,
    parse_shard,
    tree_jobs,
    tree_layout,
    write_jobs,
)
from depthloop.errors import DepthloopError, file_error
from depthloop.io.cityscapes import NOT_REGULAR
from depthloop.io.formats import read_calibration
from depthloop.io.guards import normalised
from depthloop.pipeline.sharding import interleaved_shard
from depthloop.stereo.holes import RIGHT_VIEWS

# how each layout names its right views (Cityscapes, KITTI, Middlebury), in its errors
RIGHT_VIEW_NAMES = (RIGHT_VIEWS, "image_3", "im1.png")
# the classical fills' expected-error table, where calibrate_confidence writes it (run from
# the project, like the checkpoints of NETWORK_METHODS): their --confidence reads it
CONFIDENCE_TABLE = Path("models/confidence.json")


@dataclass(frozen=True)
class Report:
    """What a command wrote: how many frames, with what, where; ``summary`` in one line."""

    frames: int
    method: str
    output: Path
    summary: str


def check_input(input: Path, kind: str, layouts: bool = True) -> None:
    """Refuse an INPUT that is neither a regular file nor a tree depthloop reads (a pipe, a
    folder of no layout, a folder named like a PNG, a missing path); ``kind`` names the file a
    user gives (e.g. "a disparity PNG"). ``layouts``: any tree layout (``tree_layout``:
    Cityscapes, KITTI, Middlebury), else a Cityscapes root only (an RGB tree)."""
    root = (
        "a tree (a Cityscapes root, a KITTI or Middlebury folder)"
        if layouts
        else "a Cityscapes root (the folder holding leftImg8bit/)"
    )
    if input.is_dir():
        found = "a folder, not a PNG file," if input.suffix.lower() == ".png" else "a folder"
        if layouts:
            try:
                tree_layout(input)
            except DepthloopError:
                if input.suffix.lower() != ".png":
                    raise  # its own message: what each layout would hold
                raise file_error(
                    input, f"is {found} and holds no tree depthloop reads; give {kind} or {root}"
                ) from None
        elif not (input / "leftImg8bit").is_dir():
            raise file_error(
                input,
                f"is {found} but not a Cityscapes layout (no leftImg8bit/ in it); give {kind} "
                f"or {root}",
            )
        return
    if input.exists() and not input.is_file():
        raise file_error(input, f"{NOT_REGULAR}, and give {kind} or {root}")
    if not input.is_file():
        raise file_error(input, f"missing; check the path ({kind} or {root})")


def check_shared_arguments(
    splits: object, shard: object, device: object, overwrite: object = False
) -> None:
    """The arguments ``fill_tree``, ``measure_tree`` and ``predict_tree`` share with the
    command, checked as it checks them (``depthloop.command.arguments``); ``device`` None for a
    command without one (measure)."""
    check_splits(splits)
    if shard is not None:
        parse_shard(shard)  # type: ignore[arg-type]  # a non-string is refused there, named
    if device is not None:
        check_choice("--device", device, DEVICES)
    if not isinstance(overwrite, bool):
        raise DepthloopError(f"argument --overwrite: give True or False, got {overwrite!r}")


def refuse_tree_options(input: Path, shard: str | None, cluster: str | None) -> None:
    """``shard`` and ``cluster`` split a tree: refused for a single INPUT file."""
    for flag, value in (("--shard", shard), ("--cluster", cluster)):
        if value is not None:
            raise file_error(input, f"{flag} splits a tree; INPUT is one file")


def input_jobs(
    input: Path,
    splits: list[str] | None,
    shard: str | None,
    disparity: bool,
    rgb: bool,
    right: bool = False,
    right_fix: str = "",
    maps: str | None = None,
    depth_suffix: str | None = None,
) -> list[Job]:
    """The jobs of a tree INPUT (any layout: ``tree_jobs``, with ``maps`` and ``depth_suffix``),
    or of its ``shard``; a frame without the right view it needs is named with ``right_fix`` as
    the other way out."""
    try:
        jobs = tree_jobs(input, splits, disparity, rgb, right, maps, depth_suffix)
    except DepthloopError as error:
        if right and right_fix and any(name in str(error) for name in RIGHT_VIEW_NAMES):
            raise DepthloopError(f"{error}; {right_fix}") from None
        raise
    return jobs if shard is None else interleaved_shard(jobs, *parse_shard(shard))


def write_frames(
    jobs: list[Job],
    output: Path,
    task: WorkerTask,
    fn: FrameFunction,
    description: str,
    folder: bool,
    overwrite: bool,
    cluster: str | None,
    confidence: Path | None = None,
    start=None,
    depth: Path | None = None,
    raw: Path | None = None,
) -> list[str]:
    """``write_jobs`` here (``fn(start(...))`` when given ``start``), or on the Dask cluster at
    ``cluster`` (``task`` rebuilds the whole frame function on each worker): the frames'
    warnings."""
    if cluster is None:
        return write_jobs(
            jobs, output, fn, description, folder, overwrite, confidence, start, depth, raw
        )
    return write_jobs_on_cluster(cluster, jobs, output, task, overwrite, confidence)


def check_apart(
    confidence: Path, output: Path, what: str = "confidence", other: str = "OUTPUT"
) -> None:
    """The confidence (or depth, or raw map: ``what``) output is neither ``output`` (the
    command's ``other`` output) nor inside it, nor holds it."""
    first, second = normalised(confidence).resolve(), normalised(output).resolve()
    if first == second or first in second.parents or second in first.parents:
        raise file_error(
            confidence,
            f"is, holds or lies inside {other} {output}; give the {what} its own path",
        )


def depth_file_suffix(depth: Path, folder: bool, depth_format: str | None) -> str:
    """The suffix of the depth files: a tree's from ``depth_format`` (default ``.npy``), a
    file's from its own name."""
    if folder:
        suffix = "." + (depth_format or "npy").lower().lstrip(".")
    else:
        if depth_format is not None:
            raise file_error(depth, "--depth-format is for a tree; a file's suffix says it")
        suffix = depth.suffix.lower()
    if suffix not in DEPTH_SUFFIXES:
        raise file_error(
            depth,
            f"depth is written as .npy (float32 metres) or .png (uint16 millimetres), not "
            f"{suffix or 'a file without suffix'}; give one of those",
        )
    return suffix


def check_calibrations(jobs: list[Job]) -> None:
    """Refuse, before any work, a frame without a calibration file or one that lacks what
    depth needs (each file read once)."""
    for job in jobs:
        if job.calibration is None:
            raise file_error(
                str(job.disparity or job.rgb),
                "--depth: this frame has no calibration (a Cityscapes camera/ JSON, a KITTI "
                "calib_cam_to_cam.txt or calib/ file, a Middlebury calib.txt); add it, or drop "
                "--depth",
            )
    for path in sorted({job.calibration for job in jobs if job.calibration is not None}):
        read_calibration(path)
