"""``depthloop fill`` as one call: fill one disparity map or a whole tree with any filler.

``fill_tree`` fills one map (Cityscapes PNG, KITTI PNG, PFM, ``.npy``) or a Cityscapes, KITTI
or Middlebury tree with a classical fill, the paper's networks or the guided filler, with the
command's guards (``depthloop.command.inputs``) and atomic output, in the input's own format.

    from depthloop import fill_tree

    report = fill_tree("cityscapes", "filled")  # stereo_background where there are right views
    print(report.summary)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from depthloop.command.arguments import (
    RESIZE_MODES,
    check_choice,
    checked,
    positive_number,
)
from depthloop.command.cluster import (
    WorkerTask,
    fill_function,
)
from depthloop.command.fillers import ExpectedErrors, FillerOptions, make_filler
from depthloop.command.frame_jobs import (
    TREE_LAYOUTS,
    Job,
    read_inputs,
    tree_has_right_views,
    tree_layout,
)
from depthloop.command.inputs import (
    CONFIDENCE_TABLE,
    Report,
    check_apart,
    check_calibrations,
    check_input,
    check_shared_arguments,
    depth_file_suffix,
    input_jobs,
    refuse_tree_options,
    write_frames,
)
from depthloop.errors import DepthloopError, file_error
from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.filler import CLASSICAL_FILLS, Filler
from depthloop.fill.level import Level, LevelNotMeasured, sampled, tree_level
from depthloop.fill.runtime import RUNTIMES
from depthloop.io.cityscapes import decode_disparity
from depthloop.io.formats import FORMATS, file_format
from depthloop.io.guards import check_output
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND
from depthloop.params import PARAMS_FILE, load_params
from depthloop.stereo.holes import RIGHT_VIEWS

# method -> the checkpoint kind it needs and where a pipeline writes it (run from the repo;
# <default> and <final> are params.yaml's guided.default and loop.final, as in the dvc.yaml
# files): the paper's networks by the default pipeline, the guided filler by the learned one
LEARNED_PIPELINE = "experiments/guided/dvc.yaml"
NETWORK_METHODS = {
    "guided": (GUIDED_KIND, "experiments/guided/models/{default}.pt"),
    "completion": (COMPLETION_KIND, "models/completion.pt"),
    "loop": (LOOP_KIND, "models/unet_{final}.pt"),
}
# without a params.yaml in the working folder (the command run outside the project): the
# values of the project's own params.yaml
FALLBACK_DEFAULT, FALLBACK_FINAL = "gt", 5
METHODS = (*NETWORK_METHODS, *CLASSICAL_FILLS)
# the fill with the lowest hole error on the real stereo frames of evaluate_real (README), and
# on every other test set too; it reads the right view (rightImg8bit/, or right=)
DEFAULT_METHOD = "stereo_background"
# the default where there is no right view: the best fill of the disparity map alone there
DEFAULT_WITHOUT_RIGHT = "background"
# the way out where the default's right views are missing, named in its errors
WITHOUT_RIGHT_FIX = f"or fill from the maps alone with --method {DEFAULT_WITHOUT_RIGHT}"


def default_checkpoint(method: str, params_path: Path = Path(PARAMS_FILE)) -> tuple[Path, str]:
    """Where the pipeline writes network ``method``'s checkpoint, and where that path came from.

    The guided filler's and the loop's names come from ``params_path`` (``guided.default``,
    ``loop.final``); without that file, from the project's own values (``FALLBACK_DEFAULT``,
    ``FALLBACK_FINAL``), and the second item says so.
    """
    if params_path.is_file():
        params = load_params(params_path)
        default, final = params.guided.default, params.loop.final
        source = f"{params_path}: guided.default {default}, loop.final {final}"
    else:
        default, final = FALLBACK_DEFAULT, FALLBACK_FINAL
        source = f"no {params_path} in this folder: the project's defaults {default} and {final}"
    return Path(NETWORK_METHODS[method][1].format(default=default, final=final)), source


def input_has_right_views(input: Path, right: Path | None) -> bool:
    """Whether INPUT comes with right views: a tree's (``rightImg8bit/``, ``image_3/``,
    ``im1.png``), a file's ``right``."""
    return tree_has_right_views(input) if input.is_dir() else right is not None


@dataclass(frozen=True)
class ConfidenceRequest:
    """The confidence a fill writes beside its maps: where, from which expected-error table,
    at which level (each None where not given)."""

    path: Path | None  # --confidence: where it is written (None: it is not)
    table: Path | None  # --confidence-table (None: CONFIDENCE_TABLE, where one is read)
    level: float | None  # --confidence-level (None: measured on the input, or 1)


@dataclass(frozen=True)
class DepthRequest:
    """The metric depth a fill writes beside its maps (``path`` None: none)."""

    path: Path | None  # --depth: a file for one map, a folder for a tree
    format: str | None  # --depth-format: a tree's files, npy or png
    calibration: Path | None  # --calibration: one map's rig
    suffix: str | None  # the depth files' suffix (``depth_file_suffix``), None without depth


@dataclass(frozen=True)
class FillRequest:
    """``fill_tree``'s arguments, checked once, as one value: what the steps of the fill read."""

    input: Path
    output: Path
    method: str | None
    model: Path | None
    loop_model: Path | None
    rgb: Path | None
    right: Path | None
    confidence: ConfidenceRequest
    depth: DepthRequest
    splits: list[str] | None
    shard: str | None
    cluster: str | None
    overwrite: bool
    device: str
    resize: str
    runtime: str
    gated: bool
    format: str | None  # --format as given
    maps: str | None
    folder: bool  # INPUT is a tree
    map_format: str | None  # one file's format, told by its suffix or by --format

    @property
    def default(self) -> bool:
        """Whether the filler is the default's (no method, model or loop model given)."""
        return self.method is None and self.model is None and self.loop_model is None


def fill_request(input: str | Path, output: str | Path, **given) -> FillRequest:
    """``fill_tree``'s arguments checked as the command checks them, and what they tell of the
    input (a tree or one file, and a file's format), before any filler is made."""
    paths = ("model", "loop_model", "rgb", "right", "confidence", "depth", "calibration")
    for name in paths:
        given[name] = None if given[name] is None else Path(given[name])
    input, output = Path(input), Path(output)
    check_shared_arguments(given["splits"], given["shard"], given["device"], given["overwrite"])
    check_choice("--resize", given["resize"], RESIZE_MODES)
    check_choice("--runtime", given["runtime"], RUNTIMES)
    level = given["confidence_level"]
    if level is not None:
        level = checked("--confidence-level", positive_number, level)
        if given["confidence"] is None:
            raise DepthloopError(
                "--confidence-level states the level of the confidence --confidence writes; "
                "pass --confidence PATH too, or drop --confidence-level"
            )
    check_input(input, "a disparity PNG")
    folder = input.is_dir()
    map_format = None if folder else file_format(input, given["format"])
    depth, calibration = given["depth"], given["calibration"]
    suffix = None if depth is None else depth_file_suffix(depth, folder, given["depth_format"])
    if depth is not None and given["cluster"] is not None:
        raise file_error(depth, "--depth is written here, not on a cluster; drop --cluster")
    if calibration is not None and (folder or depth is None):
        raise file_error(
            calibration,
            "--calibration is the rig of one map's --depth; "
            + ("a tree's frames have their own" if folder else "pass --depth OUT too"),
        )
    request = FillRequest(
        input=input,
        output=output,
        method=given["method"],
        model=given["model"],
        loop_model=given["loop_model"],
        rgb=given["rgb"],
        right=given["right"],
        confidence=ConfidenceRequest(given["confidence"], given["confidence_table"], level),
        depth=DepthRequest(depth, given["depth_format"], calibration, suffix),
        splits=given["splits"],
        shard=given["shard"],
        cluster=given["cluster"],
        overwrite=given["overwrite"],
        device=given["device"],
        resize=given["resize"],
        runtime=given["runtime"],
        gated=given["gated"],
        format=given["format"],
        maps=given["maps"],
        folder=folder,
        map_format=map_format,
    )
    if not folder and request.default and request.rgb is not None and request.right is None:
        raise file_error(
            request.rgb,
            f"given with --rgb, but no --right: the default, {DEFAULT_METHOD}, reads the "
            f"left and the right view; pass --right PATH too, or --method "
            f"{DEFAULT_WITHOUT_RIGHT} without --rgb for the map alone",
        )
    return request


def filler_options(request: FillRequest) -> FillerOptions:
    """The options of the filler ``fill_tree`` runs.

    ``model`` runs whatever network its checkpoint holds (``method`` names which kind it must
    be, if given); ``loop_model`` a loop checkpoint; otherwise ``method`` (default
    ``DEFAULT_METHOD``, or ``DEFAULT_WITHOUT_RIGHT`` where INPUT has no right views), a network
    with the checkpoint the pipeline writes for it. A classical fill's ``--confidence`` reads
    its expected errors from the table, a guided filler's ``--confidence`` (calibrated by it)
    and ``--gated`` the default fill's.
    """
    method, model, loop_model = request.method, request.model, request.loop_model
    if method is not None:
        check_choice("--method", method, METHODS)
    if request.default:
        has_right = input_has_right_views(request.input, request.right)
        method = DEFAULT_METHOD if has_right else DEFAULT_WITHOUT_RIGHT
    if model is not None and loop_model is not None:
        raise DepthloopError("--model and --loop-model name two networks; give one")
    if loop_model is not None:
        if method not in (None, "loop"):
            raise DepthloopError(f"--loop-model runs the loop model; drop --method {method}")
        options = _network(request, "loop", loop_model, LOOP_KIND)
    elif method in CLASSICAL_FILLS:
        if model is not None:
            raise file_error(model, f"--method {method} is a classical fill; drop --model")
        options = FillerOptions(method)
    elif model is not None:
        kind = None if method is None else NETWORK_METHODS[method][0]
        options = _network(request, method, model, kind)
    else:
        assert method is not None  # a classical or network method, or a model given
        kind = NETWORK_METHODS[method][0]
        options = _network(request, method, _pipeline_checkpoint(method), kind)
    return _with_table(request, options)


def _network(
    request: FillRequest, name: str | None, checkpoint: Path, kind: str | None
) -> FillerOptions:
    """The options of a network's filler, run as the request says."""
    return FillerOptions(name, checkpoint, kind, request.device, request.resize, request.runtime)


def _pipeline_checkpoint(method: str) -> Path:
    """The checkpoint the pipeline writes for network ``method``, refused where missing."""
    checkpoint, source = default_checkpoint(method)
    if not checkpoint.is_file():
        kind = NETWORK_METHODS[method][0]
        pipeline = f"dvc repro {LEARNED_PIPELINE}" if kind == GUIDED_KIND else "dvc repro"
        raise file_error(
            checkpoint,
            f"missing: --method {method} reads the checkpoint the pipeline "
            f"writes here ({source}); run {pipeline} in the project, or pass --model PATH",
        )
    return checkpoint


def _with_table(request: FillRequest, options: FillerOptions) -> FillerOptions:
    """``options`` with the expected-error table where ``--confidence`` or ``--gated`` reads
    it (its level 1 here: ``measured_level`` states it), refused where it is missing."""
    confidence, given_table = request.confidence.path, request.confidence.table
    if given_table is not None and confidence is None and not request.gated:
        raise file_error(
            given_table,
            "given with --confidence-table, but neither --confidence nor --gated reads it; "
            "drop --confidence-table",
        )
    if request.gated and options.name not in (None, "guided"):
        raise DepthloopError(
            f"--gated gates the guided filler (--method guided, or --model with a guided "
            f"checkpoint); the {options.name} fill is not it"
        )
    network = options.checkpoint is not None
    guided = network and options.kind in (None, GUIDED_KIND)
    if not (request.gated or (confidence is not None and (not network or guided))):
        return options
    table = CONFIDENCE_TABLE if given_table is None else Path(given_table)
    filler_name = "guided filler" if network else f"{options.name} fill"
    flag = "--gated" if request.gated else f"--confidence with the {filler_name}"
    if not table.is_file():
        fix = (
            "run dvc repro in the project, or pass --confidence-table PATH"
            if given_table is None
            else "check the path"
        )
        raise file_error(
            table,
            f"missing: {flag} reads the expected-error table calibrate_confidence "
            f"writes here; {fix}",
        )
    # absolute: a worker of --cluster, in another folder, reads the same file
    expected = ExpectedErrors(table.resolve())
    kind = options.kind if network else None
    return dataclasses.replace(options, kind=kind, expected=expected, gated=request.gated)


def check_filler_reads(request: FillRequest, filler: Filler) -> None:
    """Refuse a view or a confidence the filler does not read or give."""
    if request.rgb is not None and not filler.needs_rgb:
        raise file_error(
            request.rgb,
            f"given with --rgb, but the {filler.name} filler does not read RGB; drop --rgb",
        )
    if request.confidence.path is not None and not filler.gives_confidence:
        raise file_error(
            request.confidence.path,
            f"--confidence: the {filler.name} filler gives no confidence (the guided filler and "
            "the classical fills do)",
        )
    if request.right is not None and not (filler.needs_right or filler.reads_right):
        raise file_error(
            request.right,
            f"given with --right, but the {filler.name} filler does not read the right view; "
            "drop --right",
        )


def fill_jobs(request: FillRequest, filler: Filler) -> list[Job]:
    """The frames to fill: a tree's (or its shard's), with the views the filler reads, or the
    one file's; refused where the input lacks what the filler or an option needs."""
    input, depth = request.input, request.depth
    if request.folder:
        views = (("--rgb", request.rgb, "leftImg8bit"), ("--right", request.right, RIGHT_VIEWS))
        for flag, value, kind in views:
            if value is not None:
                raise file_error(value, f"{flag} is for one disparity file; a tree has {kind}/")
        # a filler that reads the right view when there is one (guided) reads the tree's
        reads = filler.needs_right or (filler.reads_right and tree_has_right_views(input))
        right_fix = WITHOUT_RIGHT_FIX if request.default and filler.name == DEFAULT_METHOD else ""
        jobs = input_jobs(
            input,
            request.splits,
            request.shard,
            True,
            filler.needs_rgb,
            reads,
            right_fix,
            request.maps,
            depth.suffix,
        )
        if request.format is not None and request.format != jobs[0].format:
            raise file_error(
                input,
                f"this tree's maps are {jobs[0].format} maps; drop --format {request.format}",
            )
    else:
        if filler.needs_rgb and request.rgb is None:
            raise file_error(
                input, f"the {filler.name} filler reads the RGB image; pass --rgb PATH"
            )
        if filler.needs_right and request.right is None:
            raise file_error(
                input, f"the {filler.name} filler reads the right view; pass --right PATH"
            )
        refuse_tree_options(input, request.shard, request.cluster)
        if request.maps is not None:
            raise file_error(input, "--maps names the maps of a tree; INPUT is one file")
        if depth.path is not None and depth.calibration is None:
            raise file_error(
                input,
                "--depth: one map's depth needs its rig; pass --calibration PATH (a Cityscapes "
                "camera JSON, a KITTI calib_cam_to_cam.txt, a Middlebury calib.txt)",
            )
        assert request.map_format is not None  # a file's format, told or given
        job = Job(input, request.rgb, Path(), request.right, request.map_format, depth.calibration)
        jobs = [dataclasses.replace(job, depth=depth.path)]
    if depth.path is not None:
        check_calibrations(jobs)
    return jobs


def check_fill_outputs(request: FillRequest, options: FillerOptions) -> None:
    """Refuse, before any work, an output, confidence or depth that may not be written, or
    one inside another."""
    table = None if options.expected is None else options.expected.table
    inputs = [
        request.input,
        options.checkpoint,
        request.rgb,
        request.right,
        table,
        request.depth.calibration,
    ]
    suffix = None if request.map_format is None else FORMATS[request.map_format].suffix
    output, confidence, depth = request.output, request.confidence.path, request.depth.path
    guards = {"overwrite": request.overwrite, "folder": request.folder}
    check_output(output, inputs, suffix=suffix, **guards)
    if confidence is not None:
        check_apart(confidence, output)
        check_output(confidence, inputs, suffix=suffix, **guards)
    if depth is not None:
        for other, name in ((output, "OUTPUT"), (confidence, "--confidence")):
            if other is not None:
                check_apart(depth, other, "depth", name)
        check_output(depth, inputs, suffix=request.depth.suffix, **guards)


def measured_level(
    request: FillRequest, options: FillerOptions, jobs: list[Job]
) -> tuple[FillerOptions, str]:
    """``options`` with the table at the input's level (or the given one) where a confidence
    is written, and the summary's note on that level ("" where none is written: the gate
    alone reads the fitted table)."""
    if options.expected is None or request.confidence.path is None:
        return options, ""
    # the table's fill: a classical fill's own, the default's for a guided filler
    name = str(options.name)
    if options.checkpoint is not None:
        from depthloop.learned.gated import GATE_DEFAULT  # a guided filler: the default's

        name = GATE_DEFAULT[jobs[0].right is not None]
    level = request.confidence.level
    if level is None:
        measured, why_not = _input_level(options.expected.table, name, jobs, request)
        level = 1.0 if measured is None else measured.level
        note = f"; {measured.describe(name) if measured else why_not}"
    else:
        note = f"; confidence level {level:g} (given)"
    return (options if level == 1.0 else options.at_level(level)), note


def fill_summary(
    request: FillRequest, filler: Filler, jobs: list[Job], level_note: str, warnings: list
) -> str:
    """The command's one line: what was filled with what, where, and what it noticed."""
    confidence, depth = request.confidence.path, request.depth.path
    written = f" and its confidence into {confidence}" if confidence else ""
    written += f", metric depth into {depth}" if depth else ""
    fallback = ""
    if request.default and filler.name == DEFAULT_WITHOUT_RIGHT:
        views = dict(zip(TREE_LAYOUTS, ("rightImg8bit/", "image_3/", "im1.png"), strict=True))
        missing = (
            f"INPUT has no {views[tree_layout(request.input)]}" if request.folder else "no --right"
        )
        fallback = f" ({missing}: the default, {DEFAULT_METHOD}, reads the right views)"
    warned = f"; {len(warnings)} warning(s) above, each naming its frame" if warnings else ""
    return (
        f"filled {len(jobs)} frame(s) with {filler.name} into {request.output}{written}"
        f"{fallback}{level_note}{warned}"
    )


def fill_tree(
    input: str | Path,
    output: str | Path,
    *,
    method: str | None = None,
    model: str | Path | None = None,
    loop_model: str | Path | None = None,
    rgb: str | Path | None = None,
    right: str | Path | None = None,
    confidence: str | Path | None = None,
    splits: list[str] | None = None,
    shard: str | None = None,
    cluster: str | None = None,
    overwrite: bool = False,
    device: str = "auto",
    resize: str = "nearest",
    runtime: str = "auto",
    confidence_table: str | Path | None = None,
    gated: bool = False,
    confidence_level: float | None = None,
    format: str | None = None,
    maps: str | None = None,
    depth: str | Path | None = None,
    depth_format: str | None = None,
    calibration: str | Path | None = None,
) -> Report:
    """Fill the holes of one disparity map or of every frame of a tree, as ``depthloop fill``.

    The output keeps the input's format and layout (docs/formats.md); measured pixels stay
    bit-exact. Every argument is checked, and every output guarded, before any work; the output
    is written atomically: complete or not at all.

    Args:
        input: one map file (a Cityscapes uint16 PNG, a KITTI PNG with ``format="kitti"``, a
            PFM or a ``.npy`` map of float32 px; told by its suffix or by ``format``), or a tree:
            Cityscapes (``leftImg8bit/``, ``disparity/``, ``rightImg8bit/``), KITTI
            (``image_2/``, ``image_3/``, ``disp_occ_0/`` or ``disp_noc_0/``) or Middlebury
            scenes (``im0.png``, ``im1.png``, ``disp0.pfm``), told apart by their layout.
        output: the filled map file for one map, or the root receiving the tree's layout.
        method: a classical fill (``depthloop.fill.filler.CLASSICAL_FILLS``) or ``guided`` /
            ``completion`` / ``loop`` (the checkpoint the pipeline writes); default
            ``stereo_background`` where INPUT has right views, else ``background``.
        model: any guided, completion or loop checkpoint (``method``, if given, names its kind).
        loop_model: a loop checkpoint.
        rgb, right: one map's left and right views (uint8 RGB PNGs of the map's size); a
            tree has its own.
        confidence: also write the per-pixel confidence there (uint16 PNG, 65535 = 1: a
            measured pixel), a classical fill's from the expected-error table, a guided
            filler's calibrated by it.
        splits: a Cityscapes tree's splits (default: every split).
        shard: ``"I/N"``: only frames I, I + N, ... of the tree's sorted frames.
        cluster: a Dask scheduler address: the frames filled on its workers.
        overwrite: replace an output depthloop wrote earlier.
        device: a network's device, ``auto`` (CUDA when present), ``cpu`` or ``cuda``.
        resize: how the paper's networks resize the map to their input, ``nearest`` or
            ``linear``.
        runtime: what runs the guided filler's network (``depthloop.fill.runtime.RUNTIMES``).
        confidence_table: the expected-error table (default ``CONFIDENCE_TABLE``, the one
            ``calibrate_confidence`` writes).
        gated: a guided filler keeps the default fill's value wherever the table expects it
            to err less (``depthloop.learned.gated``).
        confidence_level: the level the table states its errors at (1: as calibrated);
            default: measured on up to ``LEVEL_FRAMES`` of the input's frames with their left
            views (``depthloop.fill.level``), 1 without one.
        format: one file's format (``depthloop.io.formats.FORMAT_NAMES``), or a tree's, checked.
        maps: a KITTI tree's folder of maps, or a Middlebury scene's map file name.
        depth: also write each frame's metric depth there (a file for one map, a folder for
            a tree), from the frame's own calibration.
        depth_format: a tree's depth files, ``npy`` (float32 m, the default) or ``png``
            (uint16 mm); one file's suffix says it.
        calibration: one map's rig for ``depth`` (a Cityscapes camera JSON, a KITTI
            ``calib_cam_to_cam.txt``, a Middlebury ``calib.txt``).

    Returns:
        The ``Report``: frames written, the filler's name, the output and a one-line summary.

    Raises:
        DepthloopError: a bad or conflicting option, a missing or unreadable input, checkpoint
            or table, a view the filler needs and lacks, an output that may not be written;
            each names the file, the problem and the fix, and nothing is written.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> valid = np.ones((4, 6), bool)
        >>> valid[1, 2:4] = False  # a hole of two pixels between 8 px and 5 px
        >>> disparity = np.tile(np.float32([8, 8, 0, 0, 5, 5]), (4, 1))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/map.png", depthloop.encode_disparity(disparity, valid))
        ...     report = depthloop.fill_tree(f"{tmp}/map.png", f"{tmp}/filled.png")
        ...     filled, filled_valid = depthloop.decode_disparity(
        ...         depthloop.read_disparity(f"{tmp}/filled.png")
        ...     )
        >>> report.frames, report.method  # no right view: the best fill of the map alone
        (1, 'background')
        >>> bool(filled_valid.all()), filled[1].tolist()  # the far side fills the hole
        (True, [8.0, 8.0, 5.0, 5.0, 5.0, 5.0])
    """
    request = fill_request(
        input,
        output,
        method=method,
        model=model,
        loop_model=loop_model,
        rgb=rgb,
        right=right,
        confidence=confidence,
        splits=splits,
        shard=shard,
        cluster=cluster,
        overwrite=overwrite,
        device=device,
        resize=resize,
        runtime=runtime,
        confidence_table=confidence_table,
        gated=gated,
        confidence_level=confidence_level,
        format=format,
        maps=maps,
        depth=depth,
        depth_format=depth_format,
        calibration=calibration,
    )
    options = filler_options(request)
    filler = make_filler(options)
    check_filler_reads(request, filler)
    jobs = fill_jobs(request, filler)
    check_fill_outputs(request, options)
    leveled, level_note = measured_level(request, options, jobs)
    if leveled != options:
        options, filler = leveled, make_filler(leveled)
    warnings = write_frames(
        jobs,
        request.output,
        WorkerTask(fill_function, (options,)),
        filler.finish,
        "fill",
        request.folder,
        request.overwrite,
        request.cluster,
        request.confidence.path,
        filler.start,
        request.depth.path,
    )
    summary = fill_summary(request, filler, jobs, level_note, warnings)
    return Report(len(jobs), filler.name, request.output, summary)


def _input_level(
    table: Path, name: str, jobs: list[Job], request: FillRequest
) -> tuple[Level | None, str]:
    """The level (``depthloop.fill.level``) of fill ``name`` of ``table`` on up to
    ``LEVEL_FRAMES`` of the input's frames (``sampled``; a tree's whole, not its shard's),
    with their left views; None and why where it cannot be measured (an input without left
    views: a tree without ``leftImg8bit/``, one PNG without ``rgb``; a table without the fill's
    hidden MAE)."""
    calibrated = "confidence level 1 (as calibrated)"
    loaded = load_confidence_table(table)
    if not (loaded.fills[name].hidden_mae or 0.0) > 0:
        return None, (
            f"{calibrated}: {table} holds no hidden-measurement MAE of the {name} fill to "
            "measure the level against"
        )
    no_view = f"{calibrated}: no left view to measure the input's level on"
    if request.folder:
        # the whole tree's frames, whatever the shard (every shard states the same level),
        # with their left views (a fill of the map alone reads none, its level does)
        try:
            with_right = jobs[0].right is not None
            jobs = input_jobs(
                request.input, request.splits, None, True, True, with_right, maps=request.maps
            )
        except DepthloopError as error:  # e.g. no leftImg8bit/: named, the fill goes on
            return None, f"{calibrated}: {error}"
    if jobs[0].rgb is None:
        return None, no_view
    chosen = [jobs[index] for index in sampled(len(jobs))]
    frames = []
    for job in chosen:
        codes, rgb, *right = read_inputs(job)
        assert codes is not None and rgb is not None, "a fill's job reads its map and left view"
        frames.append((*decode_disparity(codes), rgb, right[0] if right else None))
    try:
        return tree_level(loaded, name, frames), calibrated
    except LevelNotMeasured as error:  # too few pixels: the table's own level, and why
        return None, f"{calibrated}: {str(error).partition('; give it with')[0]}"
