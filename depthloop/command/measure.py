"""What ``depthloop measure`` does to one stereo pair: match it, then fill the matcher's holes.

The matchers are the project's (``depthloop.stereo.matcher.MATCHERS``), by the names a user
gives (``MATCHER_NAMES``): ``sgbm``, the project's 5-path StereoSGBM with its texture test (the
measurement of the embedded data and of the real frames); ``bm``, OpenCV block matching;
``sgbm8``, StereoSGBM in its full 8-path mode. The fill is the default fill of
``depthloop fill`` on the pair's own views (``stereo_background``), or the classical fill
named.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthloop.command.fill import DEFAULT_METHOD
from depthloop.command.fillers import ExpectedErrors, FillerOptions, make_filler
from depthloop.command.frame_jobs import (
    Job,
    write_jobs,
)
from depthloop.command.inputs import (
    CONFIDENCE_TABLE,
    Report,
    check_apart,
    check_calibrations,
    check_shared_arguments,
    depth_file_suffix,
    input_jobs,
    refuse_tree_options,
)
from depthloop.errors import DepthloopError, file_error
from depthloop.fill.filler import CLASSICAL_FILLS, FilledFrame
from depthloop.io.cityscapes import encode_disparity
from depthloop.io.formats import FORMATS, file_format
from depthloop.io.guards import check_output
from depthloop.stereo.matcher import BM_BLOCK_SIZE, MATCHERS, SGBM_HH_BLOCK_SIZE

# user-facing name -> the key of ``MATCHERS`` (the real frames' names carry the window size)
MATCHER_NAMES = {
    "sgbm": "sgbm",
    "bm": f"bm{BM_BLOCK_SIZE}",
    "sgbm8": f"sgbm_hh{SGBM_HH_BLOCK_SIZE}",
}
# the project SGBM's window (params.yaml synthesize.block_size: thin poles, enough texture)
BLOCK_SIZE = 5
# the search range where none is given: driving scenes at Cityscapes' and KITTI's
# resolution hold their nearest cars within it; wider ranges cost matching time in proportion
DEFAULT_MAX_DISPARITY = 128
SEARCH_STEP = 16  # OpenCV's matchers search a multiple of 16 disparities


@dataclass(frozen=True)
class MeasuredFrame(FilledFrame):
    """A filled map and the matcher's own map it was filled from (``measured``: uint16
    Cityscapes codes (H, W), 0 at the matcher's holes)."""

    measured: np.ndarray | None = None


def check_matcher(name: str, max_disparity: int) -> str:
    """The ``MATCHERS`` key of matcher ``name``, its search range checked.

    Raises:
        DepthloopError: an unknown name, or a range that is not a positive multiple of 16.
    """
    if name not in MATCHER_NAMES:
        raise DepthloopError(f"--matcher {name}: give one of {', '.join(MATCHER_NAMES)}")
    if max_disparity < SEARCH_STEP or max_disparity % SEARCH_STEP:
        raise DepthloopError(
            f"--max-disparity {max_disparity}: give a positive multiple of {SEARCH_STEP} "
            "(OpenCV's matchers search in steps of 16), e.g. 128"
        )
    return MATCHER_NAMES[name]


def measure_parts(
    matcher: str, max_disparity: int, options: FillerOptions
) -> tuple[Callable[..., tuple], Callable[[tuple], MeasuredFrame]]:
    """``(start, finish)``: ``start(None, left, right)`` matches the pair with ``matcher`` (a
    ``MATCHER_NAMES`` name) over ``max_disparity`` px and starts the fill of
    ``make_filler(options)`` (its confidence too, where the options name a table);
    ``finish(started)`` fills and gives the ``MeasuredFrame``. In a tree, the next pair's
    ``start`` runs in a thread of its own while this one finishes (``write_jobs``)."""
    match = MATCHERS[check_matcher(matcher, max_disparity)]
    filler = make_filler(options)

    def start(_codes: None, left: np.ndarray, right: np.ndarray) -> tuple:
        disparity, valid = match(left, right, max_disparity, BLOCK_SIZE)
        codes = encode_disparity(disparity, valid)
        return codes, filler.start(codes, left, right)

    def finish(started: tuple) -> MeasuredFrame:
        codes, prepared = started
        filled = filler.finish(prepared)
        return MeasuredFrame(filled.disparity, filled.confidence, filled.notes, measured=codes)

    return start, finish


def measure_tree(
    left: str | Path,
    right: str | Path | None,
    output: str | Path,
    *,
    matcher: str = "sgbm",
    max_disparity: int = DEFAULT_MAX_DISPARITY,
    method: str = DEFAULT_METHOD,
    format: str | None = None,
    raw: str | Path | None = None,
    confidence: str | Path | None = None,
    confidence_table: str | Path | None = None,
    depth: str | Path | None = None,
    depth_format: str | None = None,
    calibration: str | Path | None = None,
    splits: list[str] | None = None,
    shard: str | None = None,
    overwrite: bool = False,
) -> Report:
    """Measure disparity from stereo pairs, then fill its holes, as ``depthloop measure`` does.

    Args:
        left: the left view (8-bit RGB PNG) of one pair, or a tree of pairs (Cityscapes
            ``leftImg8bit/`` + ``rightImg8bit/``, KITTI ``image_2/`` + ``image_3/``, Middlebury
            scenes' ``im0.png`` + ``im1.png``).
        right: the right view of the pair (None for a tree).
        output: the map file for one pair (its format from ``format`` or its suffix: ``.png``
            Cityscapes, ``.pfm``, ``.npy``), or a root receiving the tree's layout (Cityscapes
            ``disparity/``, KITTI ``disp_0/``, Middlebury ``disp0.pfm`` per scene).
        matcher: ``sgbm`` (the project's), ``bm`` (block matching) or ``sgbm8`` (8-path).
        max_disparity: the search range, px, a multiple of 16.
        method: the fill of the matcher's holes (default: the default fill, on the pair).
        raw: also write the matcher's own map, holes and all, there (same layout and format).
        confidence: also write the fill's confidence there (``fill_tree``'s; with
            ``confidence_table``, default ``CONFIDENCE_TABLE``, at its calibrated level).
        depth, depth_format, calibration: metric depth, as ``fill_tree`` writes it.
        splits, shard, overwrite: as ``fill_tree``.

    Returns:
        The ``Report``: frames written, the fill, the output.

    Raises:
        DepthloopError: a bad option, a missing or unreadable view, views of different sizes,
            an output that may not be written; nothing is written.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> left = np.random.default_rng(0).integers(0, 256, (32, 64, 3), dtype=np.uint8)
        >>> right = np.roll(left, -4, axis=1)  # a textured plane 4 px away
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/left.png", left)
        ...     depthloop.write_png(f"{tmp}/right.png", right)
        ...     report = depthloop.measure_tree(
        ...         f"{tmp}/left.png", f"{tmp}/right.png", f"{tmp}/disp.pfm", max_disparity=16
        ...     )
        ...     disparity = depthloop.read_pfm(f"{tmp}/disp.pfm")
        >>> report.frames, report.method  # matched with sgbm, then filled with the default
        (1, 'stereo_background')
        >>> disparity.shape, bool(np.isfinite(disparity).all()), float(np.median(disparity))
        ((32, 64), True, 4.0)
    """
    left, output = Path(left), Path(output)
    right_view, raw_path, confidence_path, depth_path, calibration_path = (
        None if value is None else Path(value)
        for value in (right, raw, confidence, depth, calibration)
    )
    check_shared_arguments(splits, shard, None, overwrite)
    check_matcher(matcher, max_disparity)
    if method not in CLASSICAL_FILLS:
        raise DepthloopError(f"--method {method}: measure fills with a classical fill")
    folder = left.is_dir()
    depth_suffix = (
        None if depth_path is None else depth_file_suffix(depth_path, folder, depth_format)
    )
    options = _filler_options(method, confidence_path, confidence_table)
    jobs, suffix = _measure_jobs(
        left, right_view, output, format, splits, shard, depth_path, calibration_path, depth_suffix
    )
    sides = {"confidence": confidence_path, "raw": raw_path, "depth": depth_path}
    inputs = [left, right_view, calibration_path]
    _check_outputs(output, sides, suffix, depth_suffix, inputs, overwrite, folder)
    start, finish = measure_parts(matcher, max_disparity, options)
    write_jobs(
        jobs,
        output,
        finish,
        "measure",
        folder,
        overwrite,
        confidence_path,
        start,
        depth_path,
        raw_path,
    )
    extras = [
        f"{what} into {path}"
        for what, path in (
            ("the matcher's map", raw_path),
            ("confidence", confidence_path),
            ("depth", depth_path),
        )
        if path is not None
    ]
    summary = (
        f"measured {len(jobs)} pair(s) with {matcher} over {max_disparity} px, filled with "
        f"{method}, into {output}" + "".join(f", {extra}" for extra in extras)
    )
    return Report(len(jobs), method, output, summary)


def _filler_options(
    method: str, confidence: Path | None, confidence_table: str | Path | None
) -> FillerOptions:
    """The classical fill ``method``, with the expected-error table where ``--confidence`` is
    written (refused where it is missing, or given without ``--confidence``)."""
    if confidence is None:
        if confidence_table is not None:
            raise file_error(Path(confidence_table), "given without --confidence; drop it")
        return FillerOptions(method)
    table = CONFIDENCE_TABLE if confidence_table is None else Path(confidence_table)
    if not table.is_file():
        raise file_error(
            table,
            "missing: --confidence reads the expected-error table calibrate_confidence "
            "writes here; run dvc repro in the project, or pass --confidence-table PATH",
        )
    return FillerOptions(method, device="cpu", expected=ExpectedErrors(table.resolve()))


def _measure_jobs(
    left: Path,
    right: Path | None,
    output: Path,
    format: str | None,
    splits: list[str] | None,
    shard: str | None,
    depth: Path | None,
    calibration: Path | None,
    depth_suffix: str | None,
) -> tuple[list[Job], str | None]:
    """The pairs to measure: a tree's (or its shard's) or the one pair's, and the suffix of
    one pair's output map (None for a tree); refused where a view or a rig is missing."""
    if left.is_dir():
        if right is not None:
            raise file_error(right, "LEFT is a tree of pairs; give no RIGHT")
        if calibration is not None:
            raise file_error(calibration, "a tree's frames have their own calibration")
        jobs = input_jobs(left, splits, shard, False, True, True, "", None, depth_suffix)
        if format is not None and format != jobs[0].format:
            raise file_error(
                left, f"this tree's maps are written as {jobs[0].format}; drop --format"
            )
        suffix = None
    else:
        if right is None:
            raise file_error(left, "is one view; give LEFT RIGHT OUTPUT, or a tree of pairs")
        for view in (left, right):
            if not view.is_file():
                raise file_error(view, "missing; give the pair's left and right PNG views")
        refuse_tree_options(left, shard, None)
        map_format = file_format(output, format) if format or output.suffix else None
        if map_format is None:
            raise file_error(output, "give the output map a suffix (.png, .pfm, .npy)")
        suffix = FORMATS[map_format].suffix
        if depth is not None and calibration is None:
            raise file_error(left, "--depth: the pair's depth needs its rig; pass --calibration")
        jobs = [Job(None, left, Path(), right, map_format, calibration, depth)]
    if depth is not None:
        check_calibrations(jobs)
    return jobs, suffix


def _check_outputs(
    output: Path,
    sides: dict[str, Path | None],
    suffix: str | None,
    depth_suffix: str | None,
    inputs: list[Path | None],
    overwrite: bool,
    folder: bool,
) -> None:
    """Refuse, before any work, an output map, confidence, matcher's map or depth that may not
    be written, or one inside another."""
    check_output(output, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    others = ((output, "OUTPUT"), (sides["confidence"], "--confidence"), (sides["raw"], "--raw"))
    for flag, side in sides.items():
        if side is None:
            continue
        for other, name in others:
            if other is not None and other is not side:
                check_apart(side, other, flag, name)
        side_suffix = depth_suffix if flag == "depth" else suffix
        check_output(side, inputs, overwrite=overwrite, folder=folder, suffix=side_suffix)
