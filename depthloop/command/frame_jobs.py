"""The frames a command processes, and writing their results: one job per frame of a tree
(Cityscapes, KITTI or Middlebury, ``tree_layout``) or one file, an interleaved share of them for
``--shard I/N``, and the atomic, pipelined writing of what a function makes of each
(``write_jobs``), in the input map's own format (``depthloop.io.formats``), with its metric
depth where asked."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from depthloop.errors import DepthloopError, FrameProblem, Incomplete, file_error
from depthloop.fill.filler import NoMeasuredPixel, encode_confidence
from depthloop.io.atomic import atomic_dirs, atomic_files
from depthloop.io.calibration import StereoCalibration, encode_depth, npy_bytes
from depthloop.io.cityscapes import (
    SUFFIX,
    discover_frames,
    encode_png,
    frame_path,
    is_hidden,
    read_rgb,
    stderr_visible,
    write_file,
)
from depthloop.io.formats import (
    CITYSCAPES,
    FORMATS,
    KITTI,
    PFM,
    MapFrame,
    file_format,
    read_calibration,
    read_map,
)
from depthloop.io.kitti import check_kitti_views, discover_kitti, is_kitti_tree, view_folders
from depthloop.io.middlebury import discover_scenes, is_middlebury
from depthloop.io.pfm import encode_pfm
from depthloop.io.streams import BackgroundWriter, prefetched
from depthloop.stereo.holes import RIGHT_VIEWS

# what a command does to one frame: (disparity codes, RGB[, right RGB]) -> codes or a FilledFrame
FrameFunction = Callable[..., object]


CITYSCAPES_LAYOUT, KITTI_LAYOUT, MIDDLEBURY_LAYOUT = "cityscapes", "kitti", "middlebury"
TREE_LAYOUTS = (CITYSCAPES_LAYOUT, KITTI_LAYOUT, MIDDLEBURY_LAYOUT)
# what a tree of each layout holds at its top, named where a folder is none of them
LAYOUT_SIGNS = "leftImg8bit/ (Cityscapes), image_2/ (KITTI) or im0.png (a Middlebury scene)"
DEPTH_SUFFIXES = (".npy", ".png")  # float32 metres; uint16 millimetres


@dataclass(frozen=True)
class Job:
    """One frame to process: its input files and its output path relative to the output;
    the map's format (the output is written in it), and for its metric depth the frame's
    calibration file and the depth's path relative to the depth output."""

    disparity: Path | None
    rgb: Path | None
    output: Path
    right: Path | None = None  # the right view, for a filler that reads it
    format: str = CITYSCAPES
    calibration: Path | None = None
    depth: Path | None = None


# what the writer needs of a frame beside the fill's result: the map as read (written back in
# its own format; None where the job reads none: a matcher's), the rig its depth is computed
# with (None: no depth asked) and the format the map is written in
Written = tuple[MapFrame | None, StereoCalibration | None, str]
MEASURED_KITTI_MAPS = "disp_0"  # where KITTI's benchmark takes a method's maps


def read_inputs(job: Job) -> tuple[np.ndarray | None, ...]:
    """Read a job's disparity codes and RGB image (and its right view, if the job has one:
    then a third item); their sizes must agree."""
    return read_frame(job)[0]


def read_frame(job: Job) -> tuple[tuple[np.ndarray | None, ...], Written]:
    """``read_inputs`` of a job, and what its writer needs (``Written``): the map as read in
    its format (as Cityscapes codes in the inputs) and, where the job has a depth path, its
    calibration (refused by name where the frame has none)."""
    original = None
    if job.disparity is not None:
        original = read_map(job.disparity, job.format)
    rig = None
    if job.depth is not None:
        if job.calibration is None:
            raise file_error(
                str(job.disparity or job.rgb),
                "--depth: this frame has no calibration (a Cityscapes camera JSON, a KITTI "
                "calib_cam_to_cam.txt or calib file, a Middlebury calib.txt); add it, or give "
                "one with --calibration for a single file",
            )
        rig = read_calibration(job.calibration)
    codes = None if original is None else original.codes()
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
    if codes is None and rgb is not None and right is not None and rgb.shape != right.shape:
        raise file_error(
            str(job.rgb),
            f"size {rgb.shape[1]}x{rgb.shape[0]} differs from its right view {job.right} "
            f"({right.shape[1]}x{right.shape[0]}); give the two views of one rectified pair",
        )
    inputs = (codes, rgb) if job.right is None else (codes, rgb, right)
    return inputs, (original, rig, job.format)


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


def tree_layout(root: Path) -> str:
    """The layout of the tree at ``root`` (``TREE_LAYOUTS``): Cityscapes where it holds
    ``leftImg8bit/`` or ``disparity/``, KITTI where ``image_2/``, Middlebury where it is a
    scene folder (``im0.png``) or holds some.

    Raises:
        DepthloopError: none of them, naming what each would hold.
    """
    if (root / "leftImg8bit").is_dir() or (root / "disparity").is_dir():
        return CITYSCAPES_LAYOUT
    if is_kitti_tree(root):
        return KITTI_LAYOUT
    if root.is_dir() and is_middlebury(root):
        return MIDDLEBURY_LAYOUT
    inner = sorted(child.name for child in root.iterdir() if is_kitti_tree(child))
    hint = (
        f"; KITTI's trees are the folders holding image_2/: give {root / inner[0]}" if inner else ""
    )
    raise file_error(root, f"is no tree depthloop reads: it holds none of {LAYOUT_SIGNS}{hint}")


def tree_has_right_views(root: Path) -> bool:
    """Whether a tree has right views: ``rightImg8bit/`` (Cityscapes), ``image_3/`` or
    ``colored_1/`` (KITTI),
    an ``im1.png`` in its first scene (Middlebury)."""
    layout = tree_layout(root)
    if layout == CITYSCAPES_LAYOUT:
        return (root / RIGHT_VIEWS).is_dir()
    if layout == KITTI_LAYOUT:
        return view_folders(root)[1].is_dir()
    return discover_scenes(root, "")[0].right.is_file()


def depth_relative(output: Path, suffix: str) -> Path:
    """Where a frame's depth goes below the depth output: the map's relative path with its
    maps folder named ``depth`` (``disparity/``, ``disp_occ_0/``), ``_disparity`` and
    ``disp0`` in its name ``_depth`` and ``depth0``, and ``suffix``."""
    parts = list(output.parts)
    if len(parts) > 1 and (parts[0] == "disparity" or parts[0].startswith("disp")):
        parts[0] = "depth"
    name = Path(parts[-1]).stem.replace("_disparity", "_depth").replace("disp0", "depth0")
    parts[-1] = name + suffix
    return Path(*parts)


def tree_jobs(
    root: Path,
    splits: list[str] | None,
    disparity: bool,
    rgb: bool,
    right: bool = False,
    maps: str | None = None,
    depth_suffix: str | None = None,
) -> list[Job]:
    """One job per frame of a tree of any layout (``tree_layout``); every frame must have the
    files it needs (its right view too, with ``right``). ``maps``: the maps folder of a KITTI
    tree or the map file of each Middlebury scene; ``depth_suffix``: each job's depth path
    (``depth_relative``) and calibration file too."""
    layout = tree_layout(root)
    if layout == KITTI_LAYOUT:
        jobs = _kitti_jobs(root, disparity, rgb, right, maps)
    elif layout == MIDDLEBURY_LAYOUT:
        jobs = _middlebury_jobs(root, disparity, rgb, right, maps)
    else:
        if maps is not None:
            raise file_error(
                root,
                "--maps names a KITTI maps folder or a Middlebury map file; "
                "a Cityscapes tree has disparity/",
            )
        jobs = _cityscapes_jobs(root, splits, disparity, rgb, right, depth_suffix is not None)
    if layout != CITYSCAPES_LAYOUT and splits:
        raise file_error(root, f"--splits picks splits of a Cityscapes tree; this is {layout}'s")
    if depth_suffix is None:
        return jobs
    return [
        dataclasses.replace(job, depth=depth_relative(job.output, depth_suffix)) for job in jobs
    ]


def _kitti_jobs(root: Path, disparity: bool, rgb: bool, right: bool, maps: str | None) -> list[Job]:
    frames = discover_kitti(root, maps, disparity)
    if rgb or right:
        check_kitti_views(frames, right)
    return [
        Job(
            frame.disparity,
            frame.left if rgb else None,
            Path(frame.disparity.parent.name if frame.disparity else MEASURED_KITTI_MAPS)
            / frame.name,
            frame.right if right else None,
            KITTI,
            frame.calibration,
        )
        for frame in frames
    ]


def _middlebury_jobs(
    root: Path, disparity: bool, rgb: bool, right: bool, maps: str | None
) -> list[Job]:
    scenes = discover_scenes(root, maps if disparity else "")
    jobs = []
    for scene in scenes:
        for path in (scene.left, scene.right) if right else (scene.left,):
            if (rgb or path == scene.right) and not path.is_file():
                raise file_error(path, f"missing; scene {scene.relative} needs it (restore it)")
        map_path = scene.disparity
        map_format = PFM if map_path is None else file_format(map_path, None)
        name = map_path.name if map_path is not None else "disp0.pfm"
        jobs.append(
            Job(
                map_path,
                scene.left if rgb else None,
                scene.relative / name,
                scene.right if right else None,
                map_format,
                scene.calibration if scene.calibration.is_file() else None,
            )
        )
    return jobs


def _cityscapes_jobs(
    root: Path,
    splits: list[str] | None,
    disparity: bool,
    rgb: bool,
    right: bool = False,
    camera: bool = False,
) -> list[Job]:
    """One job per frame of a Cityscapes tree; every frame must have the files it needs
    (its right view in ``rightImg8bit/`` too, with ``right``; with ``camera``, the job names
    its camera JSON where there is one)."""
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
    cameras = [frame_path(root, "camera", frame) for frame in frames] if camera else []
    return [
        Job(
            frame_path(root, "disparity", frame) if disparity else None,
            frame_path(root, "leftImg8bit", frame) if rgb else None,
            frame_path(Path(), "disparity", frame),
            frame_path(root, "rightImg8bit", frame) if right else None,
            calibration=cameras[number] if camera and cameras[number].is_file() else None,
        )
        for number, frame in enumerate(frames)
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
    depth: Path | None = None,
    raw: Path | None = None,
) -> list[str]:
    """Write ``fn(codes, rgb)`` of each job under the ``output`` folder, or of the one job to the
    ``output`` file, atomically: an error leaves no output. ``fn`` returns codes or a
    ``FilledFrame``; each map is written in its job's format (``write_frame``); with
    ``confidence``, its confidence goes to the same relative path there; with ``depth``, its
    metric depth to the job's depth path there (the file itself for one job); with ``raw``, the
    result's ``measured`` map (a matcher's, before the fill) to the same relative path there.
    With ``start``, the result is ``fn(start(codes, rgb))`` and, in a tree, ``start`` runs for
    the next frame in a thread of its own while the one after is read (a filler's ``start`` and
    ``finish``).
    ``replace``: an existing output (for a folder, one depthloop wrote) may be replaced;
    otherwise the run fails and keeps it. A frame of a tree with no measured pixel is skipped:
    the others are written, then ``Incomplete`` names the skipped ones. Returns the frames'
    warnings (``frame_warnings``), each printed as it comes."""
    if folder:
        process = functools.partial(write_pipelined, jobs, fn, description, start)
        pattern = written_pattern(jobs)
        return write_tree(len(jobs), output, replace, confidence, process, pattern, depth, raw)
    sides = [confidence, depth, raw]
    with atomic_files([output, *filter(None, sides)], replace=replace, marker=True) as temporaries:
        given = iter(temporaries[1:])
        confidence_tmp, depth_tmp, raw_tmp = (None if p is None else next(given) for p in sides)
        tmp = temporaries[0]
        (job,) = jobs
        try:
            inputs, written = read_frame(job)
            result = fn(*inputs) if start is None else fn(start(*inputs))
        except NoMeasuredPixel as error:
            if job.disparity is None:  # a matcher's map: the pair matched nowhere
                raise file_error(str(job.rgb), f"{error}; the matcher found no match") from None
            raise file_error(str(job.disparity), f"{error}; give a map with measurements") from None
        except FrameProblem as error:
            raise file_error(job_path(job), str(error)) from None
        write_frame(result, tmp, confidence_tmp, written, depth_tmp, raw_tmp)
    warnings = frame_warnings(job, result)
    warn(warnings)
    return warnings


def written_pattern(jobs: list[Job]) -> str:
    """The glob of the maps a tree's jobs write (what ``write_tree`` counts)."""
    if not jobs or jobs[0].format == CITYSCAPES:
        return f"*{SUFFIX['disparity']}"
    return f"*{jobs[0].output.suffix}"


def write_pipelined(
    jobs: list[Job],
    fn: FrameFunction,
    description: str,
    start: Callable[..., tuple] | None,
    tmp: Path,
    confidence_tmp: Path | None,
    depth_tmp: Path | None = None,
    raw_tmp: Path | None = None,
) -> tuple[list[Path], list[str]]:
    """Write ``fn`` of each job under ``tmp`` (its confidence under ``confidence_tmp``, its
    depth under ``depth_tmp``, its matcher's map under ``raw_tmp``) while the next frames are
    read (and ``start``ed) and the last ones written; return the skipped frames' maps and the
    frames' warnings (each printed as it comes)."""

    # a filler's ``start`` in a thread of its own, beside the reading of the next frames
    prepare = functools.partial(_started, start)
    skipped: list[Path] = []
    warnings: list[str] = []
    try:
        with (
            BackgroundWriter() as writer,
            contextlib.closing(prefetched(jobs, read_frame, then=prepare)) as frames,
            tqdm(total=len(jobs), desc=description, unit="frame") as progress,
        ):
            for job, loaded in frames:
                try:
                    inputs, written = loaded.result()
                    result = fn(*inputs)
                except NoMeasuredPixel:
                    # the map without a measurement, or the pair the matcher found none in
                    skipped.append(job.disparity or job.rgb or job.output)
                    continue
                except FrameProblem as error:
                    raise file_error(job_path(job), str(error)) from None
                finally:
                    progress.update()
                warnings += frame_warnings(job, result)
                warn(frame_warnings(job, result))
                confidence_path = None if confidence_tmp is None else confidence_tmp / job.output
                depth_path = (
                    None if depth_tmp is None or job.depth is None else depth_tmp / job.depth
                )
                raw_path = None if raw_tmp is None else raw_tmp / job.output
                writer.submit(
                    write_frame,
                    result,
                    tmp / job.output,
                    confidence_path,
                    written,
                    depth_path,
                    raw_path,
                )
            writer.close()
    except BaseException:
        # the error's line after the bar's, also when a stop signal cut the bar short
        sys.stderr.write("\n")
        raise
    return skipped, warnings


def _started(
    start: Callable[..., tuple] | None, loaded: tuple[tuple, Written]
) -> tuple[tuple, Written]:
    """``fn``'s arguments from a frame's inputs (``start``'s result, alone, where there is a
    ``start``), with what the writer needs."""
    inputs, written = loaded
    return (inputs if start is None else (start(*inputs),)), written


def write_tree(
    count: int,
    output: Path,
    replace: bool,
    confidence: Path | None,
    process: Callable[..., tuple[list[Path], list[str]]],
    pattern: str = f"*{SUFFIX['disparity']}",
    depth: Path | None = None,
    raw: Path | None = None,
) -> list[str]:
    """Run ``process(tmp, confidence_tmp[, depth_tmp, raw_tmp])`` (which writes ``count``
    frames' results there and returns the maps it skipped and the frames' warnings) into
    temporary folders, then commit them as ``output``, ``confidence``, ``depth`` and ``raw``
    together (``atomic_dirs``): an error, at any of the commits too, leaves all as they were.
    ``pattern``: the glob of the maps written. Returns the warnings."""
    sides = [confidence, depth, raw]
    with atomic_dirs([output, *filter(None, sides)], replace=replace, marker=True) as temporaries:
        given = iter(temporaries[1:])
        confidence_tmp, depth_tmp, raw_tmp = (None if p is None else next(given) for p in sides)
        tmp = temporaries[0]
        if depth is None and raw is None:
            skipped, warnings = process(tmp, confidence_tmp)
        else:
            skipped, warnings = process(tmp, confidence_tmp, depth_tmp, raw_tmp)
        expected = count - len(skipped)
        written = sum(1 for _ in tmp.rglob(pattern))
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


def frame_bytes(result, written: Written | None = None) -> bytes:
    """The map file of a frame's result (codes or a ``FilledFrame``): in the format of the
    map as read (its measured pixels as read), or where none was read in the job's format
    (a Cityscapes PNG without a job)."""
    codes = getattr(result, "disparity", result)
    if written is None:
        return encode_png(codes)
    original = _made_or_read(codes, written)
    return FORMATS[original.format].to_bytes(original.filled(codes))


def _made_or_read(codes: np.ndarray, written: Written) -> MapFrame:
    """The map as read, or where the job read none, the one ``codes`` make in its format."""
    original, _, map_format = written
    return MapFrame.from_codes(map_format, codes, Path()) if original is None else original


def confidence_bytes(result, written: Written | None = None) -> bytes:
    """The confidence file of a ``FilledFrame``: a uint16 PNG (65535 = 1) beside a PNG map,
    float32 in [0, 1] beside a PFM or ``.npy`` map (in that format)."""
    map_format = CITYSCAPES if written is None else written[2]
    if map_format in (CITYSCAPES, KITTI):
        return encode_png(encode_confidence(result.confidence))
    values = result.confidence.astype(np.float32)
    return encode_pfm(values) if map_format == PFM else npy_bytes(values)


def depth_bytes(result, written: Written, suffix: str) -> bytes:
    """The metric depth file (``suffix`` ``.npy`` or ``.png``) of a frame's filled map, from its
    measured pixels as read and its filled ones, by its rig (``written``)."""
    codes = getattr(result, "disparity", result)
    rig = written[1]
    assert rig is not None, "a depth is written with the frame's calibration"
    disparity, has_value = _made_or_read(codes, written).disparity_of(codes)
    return encode_depth(rig.depth(disparity, has_value), suffix)


def write_frame(
    result,
    path: Path,
    confidence_path: Path | None,
    written: Written | None = None,
    depth_path: Path | None = None,
    raw_path: Path | None = None,
) -> None:
    """Write a frame's map (``frame_bytes``) and, when asked, its confidence, its depth and its
    matcher's map (``result.measured``)."""
    write_file(path, frame_bytes(result, written))
    if confidence_path is not None:
        write_file(confidence_path, confidence_bytes(result, written))
    if depth_path is not None:
        assert written is not None, "a depth is written from the map as read"
        write_file(depth_path, depth_bytes(result, written, depth_path.suffix.lower()))
    if raw_path is not None:
        write_file(raw_path, frame_bytes(result.measured, written))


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
