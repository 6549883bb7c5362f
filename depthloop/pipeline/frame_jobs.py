"""The frames a command processes, and writing their results: one job per frame of a
Cityscapes tree (or one file), an interleaved share of them for ``--shard I/N``, and the
atomic, pipelined writing of what a function makes of each (``write_jobs``)."""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from depthloop.errors import DepthloopError, FrameProblem, Incomplete, file_error
from depthloop.fill.filler import NoMeasuredPixel, encode_confidence
from depthloop.io.cityscapes import (
    SUFFIX,
    discover_frames,
    frame_path,
    is_hidden,
    read_disparity,
    read_rgb,
    stderr_visible,
    write_png,
)
from depthloop.io.outputs import atomic_dirs, atomic_files
from depthloop.io.streams import BackgroundWriter, prefetched

# what a command does to one frame: (disparity codes, RGB[, right RGB]) -> codes or a FilledFrame
FrameFunction = Callable[..., object]


@dataclass(frozen=True)
class Job:
    """One frame to process: its input files and its output path relative to the output."""

    disparity: Path | None
    rgb: Path | None
    output: Path
    right: Path | None = None  # the right view, for a filler that reads it


def read_inputs(job: Job) -> tuple[np.ndarray | None, ...]:
    """Read a job's disparity codes and RGB image (and its right view, if the job has one:
    then a third item); their sizes must agree."""
    codes = None if job.disparity is None else read_disparity(job.disparity)
    rgb = None if job.rgb is None else read_rgb(job.rgb)
    right = None if job.right is None else read_rgb(job.right)
    for path, image in ((job.rgb, rgb), (job.right, right)):
        if codes is not None and image is not None and image.shape[:2] != codes.shape:
            raise file_error(
                str(job.disparity),
                f"size {codes.shape[1]}x{codes.shape[0]} does not match its RGB image {path} "
                f"({image.shape[1]}x{image.shape[0]}); give the views of the same frame, at "
                "the map's size",
            )
    return (codes, rgb) if job.right is None else (codes, rgb, right)


def found_splits(root: Path) -> list[str]:
    """The split folders under ``root/leftImg8bit`` (none if the folder is absent)."""
    images = root / "leftImg8bit"
    splits = (
        sorted(p.name for p in images.iterdir() if p.is_dir() and not is_hidden(Path(p.name)))
        if images.is_dir()
        else []
    )
    if images.is_dir() and not splits:
        raise file_error(images, "holds no split folders (e.g. train/, val/, test/)")
    return splits


def tree_jobs(
    root: Path, splits: list[str] | None, disparity: bool, rgb: bool, right: bool = False
) -> list[Job]:
    """One job per frame of a Cityscapes tree; every frame must have the files it needs
    (its right view in ``rightImg8bit/`` too, with ``right``)."""
    kinds = ("disparity",) * disparity + ("leftImg8bit",) * rgb + ("rightImg8bit",) * right
    listed_splits = splits or []
    twice = sorted({split for split in listed_splits if listed_splits.count(split) > 1})
    if twice:
        raise file_error(
            root / "leftImg8bit", f"--splits lists {', '.join(twice)} twice; give each split once"
        )
    splits = splits or found_splits(root)
    frames = discover_frames(root, splits, kinds)
    if disparity:
        # frames are listed by their left images; a disparity map without one would go unfilled
        listed = {frame_path(root, "disparity", frame) for frame in frames}
        for split in splits:
            folder = root / "disparity" / split
            for path in sorted(folder.glob(f"*/*{SUFFIX['disparity']}")):
                if path not in listed and not is_hidden(path.relative_to(folder)):
                    raise file_error(path, "no left image beside it in leftImg8bit/ (restore it)")
    return [
        Job(
            frame_path(root, "disparity", frame) if disparity else None,
            frame_path(root, "leftImg8bit", frame) if rgb else None,
            frame_path(Path(), "disparity", frame),
            frame_path(root, "rightImg8bit", frame) if right else None,
        )
        for frame in frames
    ]


def job_path(job: Job) -> Path:
    """The file that names a job's frame: its disparity map, or its RGB image."""
    path = job.disparity or job.rgb
    assert path is not None, "a job reads a map or an image"
    return path


def frame_warnings(job: Job, result: object) -> list[str]:
    """The warning lines of one frame's result (a ``FilledFrame``'s ``notes``), each naming
    the frame's map."""
    return [f"{job.disparity}: {note}" for note in getattr(result, "notes", ())]


def warn(lines: list[str]) -> None:
    """Print each warning line on stderr, above a progress bar (never while a PNG decode in
    another thread has stderr at /dev/null: ``stderr_visible``)."""
    for line in lines:
        with stderr_visible():
            tqdm.write(f"depthloop: warning: {line}", file=sys.stderr)


def write_jobs(
    jobs: list[Job],
    output: Path,
    fn: FrameFunction,
    description: str,
    folder: bool,
    replace: bool,
    confidence: Path | None = None,
    start: Callable[..., tuple] | None = None,
) -> list[str]:
    """Write ``fn(codes, rgb)`` of each job under the ``output`` folder, or of the one job to the
    ``output`` file, atomically: an error leaves no output. ``fn`` returns codes or a
    ``FilledFrame``; with ``confidence``, its confidence goes to the same relative path there.
    With ``start``, the result is ``fn(start(codes, rgb))`` and, in a tree, ``start`` runs for
    the next frame in a thread of its own while the one after is read (a filler's ``start`` and
    ``finish``).
    ``replace``: an existing output (for a folder, one depthloop wrote) may be replaced;
    otherwise the run fails and keeps it. A frame of a tree with no measured pixel is skipped:
    the others are written, then ``Incomplete`` names the skipped ones. Returns the frames'
    warnings (``frame_warnings``), each printed as it comes."""
    if folder:
        process = functools.partial(write_pipelined, jobs, fn, description, start)
        return write_tree(len(jobs), output, replace, confidence, process)
    files = [output, *filter(None, [confidence])]
    with atomic_files(files, replace=replace, marker=True) as temporaries:
        tmp, confidence_tmp = temporaries[0], None if confidence is None else temporaries[1]
        (job,) = jobs
        try:
            inputs = read_inputs(job)
            result = fn(*inputs) if start is None else fn(start(*inputs))
        except NoMeasuredPixel as error:
            raise file_error(str(job.disparity), f"{error}; give a map with measurements") from None
        except FrameProblem as error:
            raise file_error(job_path(job), str(error)) from None
        write_frame(result, tmp, confidence_tmp)
    warnings = frame_warnings(job, result)
    warn(warnings)
    return warnings


def write_pipelined(
    jobs: list[Job],
    fn: FrameFunction,
    description: str,
    start: Callable[..., tuple] | None,
    tmp: Path,
    confidence_tmp: Path | None,
) -> tuple[list[Path], list[str]]:
    """Write ``fn`` of each job under ``tmp`` (its confidence under ``confidence_tmp``) while
    the next frames are read (and ``start``ed) and the last ones written; return the skipped
    frames' maps and the frames' warnings (each printed as it comes)."""

    # a filler's ``start`` in a thread of its own, beside the reading of the next frames
    prepare = None if start is None else functools.partial(_started, start)
    skipped: list[Path] = []
    warnings: list[str] = []
    try:
        with (
            BackgroundWriter() as writer,
            contextlib.closing(prefetched(jobs, read_inputs, then=prepare)) as frames,
            tqdm(total=len(jobs), desc=description, unit="frame") as progress,
        ):
            for job, inputs in frames:
                try:
                    result = fn(*inputs.result())
                except NoMeasuredPixel:
                    if job.disparity is not None:  # always: only a disparity map can lack one
                        skipped.append(job.disparity)
                    continue
                except FrameProblem as error:
                    raise file_error(job_path(job), str(error)) from None
                finally:
                    progress.update()
                warnings += frame_warnings(job, result)
                warn(frame_warnings(job, result))
                confidence_path = None if confidence_tmp is None else confidence_tmp / job.output
                writer.submit(write_frame, result, tmp / job.output, confidence_path)
            writer.close()
    except BaseException:
        # the error's line after the bar's, also when a stop signal cut the bar short
        sys.stderr.write("\n")
        raise
    return skipped, warnings


def _started(start: Callable[..., tuple], inputs: tuple) -> tuple:
    """``fn``'s arguments from a frame's inputs: ``start``'s result, alone."""
    return (start(*inputs),)


def write_tree(
    count: int,
    output: Path,
    replace: bool,
    confidence: Path | None,
    process: Callable[[Path, Path | None], tuple[list[Path], list[str]]],
) -> list[str]:
    """Run ``process(tmp, confidence_tmp)`` (which writes ``count`` frames' results there and
    returns the maps it skipped and the frames' warnings) into temporary folders, then commit
    them as ``output`` and ``confidence`` together (``atomic_dirs``): an error, at any of the
    two commits too, leaves both as they were. Returns the warnings."""
    paths = [output, *filter(None, [confidence])]
    with atomic_dirs(paths, replace=replace, marker=True) as temporaries:
        tmp, confidence_tmp = temporaries[0], None if confidence is None else temporaries[1]
        skipped, warnings = process(tmp, confidence_tmp)
        expected = count - len(skipped)
        written = sum(1 for _ in tmp.rglob(f"*{SUFFIX['disparity']}"))
        if written != expected:  # never report a success that is not on disk
            missing = expected - written
            raise file_error(output, f"{missing} of {expected} frames were not written; none kept")
    if skipped:
        others = (
            ""
            if len(skipped) == 1
            else f" (and {len(skipped) - 1} more: " + ", ".join(map(str, skipped[1:])) + ")"
        )
        raise Incomplete(
            f"{skipped[0]}: has no measured pixel, so nothing was written for it{others}; "
            f"the other {expected} frame(s) were written to {output}; re-measure or remove "
            "those maps"
        )
    return warnings


def write_frame(result, path: Path, confidence_path: Path | None) -> None:
    """Write a frame's codes (or a ``FilledFrame``'s) and, when asked, its confidence."""
    write_png(path, getattr(result, "disparity", result))
    if confidence_path is not None:
        write_png(confidence_path, encode_confidence(result.confidence))


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` -> (I, N), 0 <= I < N: shard I of N (0-based, as SLURM array and Kubernetes
    indexed-job indices are); anything else (a tuple, an int) is refused as the command's
    text is."""
    shown = text if isinstance(text, str) else repr(text)
    index, slash, count = text.partition("/") if isinstance(text, str) else ("", "", "")
    if not (slash and index.isdigit() and count.isdigit()) or not int(index) < int(count):
        raise DepthloopError(
            f"--shard {shown}: give I/N with 0 <= I < N, e.g. --shard 0/4 for the first of 4"
        )
    return int(index), int(count)


def shard_jobs(jobs: list[Job], index: int, count: int) -> list[Job]:
    """Shard ``index`` of ``count`` of a tree's jobs: frames index, index + count, ... in the
    tree's sorted order, so the shards are disjoint and together hold every frame."""
    return jobs[index::count]
