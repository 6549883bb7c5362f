"""What each ``depthloop`` command does, as one library call with the command's guards.

``fill_tree`` fills one disparity PNG or a whole Cityscapes tree (``leftImg8bit/``,
``disparity/``, ``rightImg8bit/``) with any filler of ``depthloop.fill.filler``, ``predict_tree``
predicts disparity from RGB, ``export_checkpoint`` writes a checkpoint as ONNX. Each checks its
inputs and outputs before any work (``depthloop.io.outputs.check_output``), splits a tree with
``shard="I/N"`` or sends it to a Dask cluster (``cluster="tcp://host:8786"``), reads ahead and
writes behind in threads, and commits its output atomically: complete or not at all. A bad
input raises ``DepthloopError`` naming the file, the problem and the fix; the command prints
it as ``depthloop: error: ...`` and exits 2.

    from depthloop import fill_tree

    report = fill_tree("cityscapes", "filled")  # stereo_background where there are right views
    print(report.summary)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from depthloop.errors import DepthloopError, file_error
from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.filler import CLASSICAL_FILLS
from depthloop.fill.level import Level, LevelNotMeasured, sampled, tree_level
from depthloop.fill.runtime import RUNTIMES
from depthloop.io.cityscapes import NOT_REGULAR, decode_disparity
from depthloop.io.formats import FORMATS, file_format, read_calibration
from depthloop.io.outputs import check_output, normalised
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND
from depthloop.params import PARAMS_FILE, load_params
from depthloop.pipeline.arguments import (
    DEVICES,
    RESIZE_MODES,
    check_choice,
    check_splits,
    checked,
    positive_integer,
    positive_number,
)
from depthloop.pipeline.cluster import (
    WorkerTask,
    fill_function,
    predict_function,
    write_jobs_on_cluster,
)
from depthloop.pipeline.fillers import make_filler
from depthloop.pipeline.frame_jobs import (
    DEPTH_SUFFIXES,
    TREE_LAYOUTS,
    FrameFunction,
    Job,
    parse_shard,
    read_inputs,
    shard_jobs,
    tree_has_right_views,
    tree_jobs,
    tree_layout,
    write_jobs,
)
from depthloop.pipeline.measure import DEFAULT_MAX_DISPARITY, check_matcher, measure_parts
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
# how each layout names its right views (Cityscapes, KITTI, Middlebury), in its errors
RIGHT_VIEW_NAMES = (RIGHT_VIEWS, "image_3", "im1.png")
# the way out where the default's right views are missing, named in its errors
WITHOUT_RIGHT_FIX = f"or fill from the maps alone with --method {DEFAULT_WITHOUT_RIGHT}"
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


def filler_recipe(
    input: Path,
    method: str | None,
    model: Path | None,
    loop_model: Path | None,
    right: Path | None,
    device: str,
    resize: str,
    runtime: str,
) -> tuple[tuple, Path | None]:
    """The ``make_filler`` arguments of the filler ``fill_tree`` runs, and its checkpoint (None
    for a classical fill).

    ``model`` runs whatever network its checkpoint holds (``method`` names which kind it must
    be, if given); ``loop_model`` a loop checkpoint; otherwise ``method`` (default
    ``DEFAULT_METHOD``, or ``DEFAULT_WITHOUT_RIGHT`` where INPUT has no right views), a network
    with the checkpoint the pipeline writes for it.
    """
    if method is not None:
        check_choice("--method", method, METHODS)
    if method is None and model is None and loop_model is None:
        method = DEFAULT_METHOD if input_has_right_views(input, right) else DEFAULT_WITHOUT_RIGHT
    network = (device, resize)
    if model is not None and loop_model is not None:
        raise DepthloopError("--model and --loop-model name two networks; give one")
    if loop_model is not None:
        if method not in (None, "loop"):
            raise DepthloopError(f"--loop-model runs the loop model; drop --method {method}")
        return ("loop", loop_model, *network, LOOP_KIND, runtime), loop_model
    if method in CLASSICAL_FILLS:
        if model is not None:
            raise file_error(model, f"--method {method} is a classical fill; drop --model")
        return (method, None), None
    if model is not None:
        kind = None if method is None else NETWORK_METHODS[method][0]
        return (method, model, *network, kind, runtime), model
    assert method is not None  # a classical or network method, or a model given
    kind = NETWORK_METHODS[method][0]
    checkpoint, source = default_checkpoint(method)
    if not checkpoint.is_file():
        pipeline = f"dvc repro {LEARNED_PIPELINE}" if kind == GUIDED_KIND else "dvc repro"
        raise file_error(
            checkpoint,
            f"missing: --method {method} reads the checkpoint the pipeline "
            f"writes here ({source}); run {pipeline} in the project, or pass --model PATH",
        )
    return (method, checkpoint, *network, kind, runtime), checkpoint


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
    """The arguments ``fill_tree`` and ``predict_tree`` share with the command, checked as it
    checks them (``depthloop.pipeline.arguments``)."""
    check_splits(splits)
    if shard is not None:
        parse_shard(shard)  # type: ignore[arg-type]  # a non-string is refused there, named
    check_choice("--device", device, DEVICES)
    if not isinstance(overwrite, bool):
        raise DepthloopError(f"argument --overwrite: give True or False, got {overwrite!r}")


def _refuse_tree_options(input: Path, shard: str | None, cluster: str | None) -> None:
    """``shard`` and ``cluster`` split a tree: refused for a single INPUT file."""
    for flag, value in (("--shard", shard), ("--cluster", cluster)):
        if value is not None:
            raise file_error(input, f"{flag} splits a tree; INPUT is one file")


def _tree_jobs(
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
    return jobs if shard is None else shard_jobs(jobs, *parse_shard(shard))


def _write(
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


def _check_confidence_output(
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


def _depth_suffix(depth: Path, folder: bool, depth_format: str | None) -> str:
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


def _check_calibrations(jobs: list[Job]) -> None:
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
    """Fill the holes of one disparity map (``rgb``, ``right``: its views) or of every frame
    of a tree into ``output``, as ``depthloop fill`` does; the output keeps the input's
    format and layout (docs/formats.md).

    Inputs: a Cityscapes tree (``leftImg8bit/``, ``disparity/``, ``rightImg8bit/``), a KITTI
    tree (``image_2/``, ``image_3/``, ``disp_occ_0/`` or ``disp_noc_0/``, or ``maps``: the
    folder of the user's maps), a Middlebury scene folder or a folder of them (``im0.png``,
    ``im1.png``, ``disp0.pfm`` or ``maps``: the map file's name), told apart by their layout;
    or one file: a Cityscapes PNG, a KITTI PNG (``format="kitti"``), a PFM or a ``.npy`` map,
    told by its suffix or by ``format`` (``depthloop.io.formats.FORMAT_NAMES``).
    ``depth``: also write each frame's metric depth there (a file for one map, a folder for a
    tree, ``depth_format`` ``npy`` (float32 m) or ``png`` (uint16 mm)), from the frame's own
    calibration (a tree's camera JSON, KITTI calib file or Middlebury calib.txt; one file's
    ``calibration``).

    ``method`` is a classical fill or ``guided`` / ``completion`` / ``loop`` (the pipeline's
    checkpoint); ``model`` any guided, completion or loop checkpoint; default ``stereo_background``
    where INPUT has right views, else ``background``. ``confidence``: also write the per-pixel
    confidence there (a classical fill's from ``confidence_table``, default
    ``CONFIDENCE_TABLE``; the guided filler's calibrated by that table), the table at the
    input's level (``depthloop.fill.level``: measured on up to ``LEVEL_FRAMES`` of its frames
    with their left views, 1 without one) or at ``confidence_level`` where given (1: as
    calibrated). ``gated``: a guided filler keeps the default fill's value wherever that table
    expects it to err less (``depthloop.learned.gated``). Measured pixels stay bit-exact.
    """
    input, output = Path(input), Path(output)
    model, loop_model, rgb, right, confidence, depth, calibration = (
        None if value is None else Path(value)
        for value in (model, loop_model, rgb, right, confidence, depth, calibration)
    )
    check_shared_arguments(splits, shard, device, overwrite)
    check_choice("--resize", resize, RESIZE_MODES)
    check_choice("--runtime", runtime, RUNTIMES)
    if confidence_level is not None:
        confidence_level = checked("--confidence-level", positive_number, confidence_level)
        if confidence is None:
            raise DepthloopError(
                "--confidence-level states the level of the confidence --confidence writes; "
                "pass --confidence PATH too, or drop --confidence-level"
            )
    check_input(input, "a disparity PNG")
    folder = input.is_dir()
    map_format = None if folder else file_format(input, format)
    depth_suffix = None if depth is None else _depth_suffix(depth, folder, depth_format)
    if depth is not None and cluster is not None:
        raise file_error(depth, "--depth is written here, not on a cluster; drop --cluster")
    if calibration is not None and (folder or depth is None):
        raise file_error(
            calibration,
            "--calibration is the rig of one map's --depth; "
            + ("a tree's frames have their own" if folder else "pass --depth OUT too"),
        )
    if not folder and method is None and model is None and loop_model is None:
        if rgb is not None and right is None:
            raise file_error(
                rgb,
                f"given with --rgb, but no --right: the default, {DEFAULT_METHOD}, reads the "
                f"left and the right view; pass --right PATH too, or --method "
                f"{DEFAULT_WITHOUT_RIGHT} without --rgb for the map alone",
            )
    recipe, checkpoint = filler_recipe(
        input, method, model, loop_model, right, device, resize, runtime
    )
    table = None
    if confidence_table is not None and confidence is None and not gated:
        raise file_error(
            confidence_table,
            "given with --confidence-table, but neither --confidence nor --gated reads it; "
            "drop --confidence-table",
        )
    if gated and recipe[0] not in (None, "guided"):
        raise DepthloopError(
            f"--gated gates the guided filler (--method guided, or --model with a guided "
            f"checkpoint); the {recipe[0]} fill is not it"
        )
    # a classical fill's expected errors for its --confidence; the default's for a guided
    # filler's --confidence (calibrated by it) and for --gated
    guided = checkpoint is not None and recipe[4] in (None, GUIDED_KIND)
    if gated or (confidence is not None and (checkpoint is None or guided)):
        table = CONFIDENCE_TABLE if confidence_table is None else Path(confidence_table)
        filler_name = "guided filler" if checkpoint is not None else f"{recipe[0]} fill"
        flag = "--gated" if gated else f"--confidence with the {filler_name}"
        if not table.is_file():
            fix = (
                "run dvc repro in the project, or pass --confidence-table PATH"
                if confidence_table is None
                else "check the path"
            )
            raise file_error(
                table,
                f"missing: {flag} reads the expected-error table calibrate_confidence "
                f"writes here; {fix}",
            )
        # absolute: a worker of --cluster, in another folder, reads the same file
        kind = recipe[4] if checkpoint is not None else None
        recipe = (recipe[0], checkpoint, device, resize, kind, runtime, table.resolve(), gated)
    filler = make_filler(*recipe)
    if rgb is not None and not filler.needs_rgb:
        raise file_error(
            rgb, f"given with --rgb, but the {filler.name} filler does not read RGB; drop --rgb"
        )
    if confidence is not None and not filler.gives_confidence:
        raise file_error(
            confidence,
            f"--confidence: the {filler.name} filler gives no confidence (the guided filler and "
            "the classical fills do)",
        )
    if right is not None and not (filler.needs_right or filler.reads_right):
        raise file_error(
            right,
            f"given with --right, but the {filler.name} filler does not read the right view; "
            "drop --right",
        )
    right_fix = WITHOUT_RIGHT_FIX if method is None and filler.name == DEFAULT_METHOD else ""
    inputs = [input, checkpoint, rgb, right, table, calibration]
    suffix = None if map_format is None else FORMATS[map_format].suffix
    if folder:
        for flag, value, kind in (("--rgb", rgb, "leftImg8bit"), ("--right", right, RIGHT_VIEWS)):
            if value is not None:
                raise file_error(value, f"{flag} is for one disparity file; a tree has {kind}/")
        # a filler that reads the right view when there is one (guided) reads the tree's
        reads = filler.needs_right or (filler.reads_right and tree_has_right_views(input))
        jobs = _tree_jobs(
            input, splits, shard, True, filler.needs_rgb, reads, right_fix, maps, depth_suffix
        )
        if format is not None and format != jobs[0].format:
            raise file_error(
                input, f"this tree's maps are {jobs[0].format} maps; drop --format {format}"
            )
    else:
        if filler.needs_rgb and rgb is None:
            raise file_error(
                input, f"the {filler.name} filler reads the RGB image; pass --rgb PATH"
            )
        if filler.needs_right and right is None:
            raise file_error(
                input, f"the {filler.name} filler reads the right view; pass --right PATH"
            )
        _refuse_tree_options(input, shard, cluster)
        if maps is not None:
            raise file_error(input, "--maps names the maps of a tree; INPUT is one file")
        if depth is not None and calibration is None:
            raise file_error(
                input,
                "--depth: one map's depth needs its rig; pass --calibration PATH (a Cityscapes "
                "camera JSON, a KITTI calib_cam_to_cam.txt, a Middlebury calib.txt)",
            )
        assert map_format is not None  # a file's format, told or given
        jobs = [Job(input, rgb, Path(), right, map_format, calibration, depth)]
    if depth is not None:
        _check_calibrations(jobs)
    check_output(output, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    if confidence is not None:
        _check_confidence_output(confidence, output)
        check_output(confidence, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    if depth is not None:
        for other, name in ((output, "OUTPUT"), (confidence, "--confidence")):
            if other is not None:
                _check_confidence_output(depth, other, "depth", name)
        check_output(depth, inputs, overwrite=overwrite, folder=folder, suffix=depth_suffix)
    level_note = ""
    if table is not None and confidence is not None:  # the gate alone reads the fitted table
        # the table's fill: a classical fill's own, the default's for a guided filler
        name = recipe[0]
        if checkpoint is not None:
            from depthloop.learned.gated import GATE_DEFAULT  # a guided filler: the default's

            name = GATE_DEFAULT[jobs[0].right is not None]
        level = confidence_level
        if level is None:
            measured, why_not = _input_level(table, name, jobs, input, folder, splits, maps)
            level = 1.0 if measured is None else measured.level
            level_note = f"; {measured.describe(name) if measured else why_not}"
        else:
            level_note = f"; confidence level {level:g} (given)"
        if level != 1.0:
            recipe = (*recipe, level)
            filler = make_filler(*recipe)
    task = WorkerTask(fill_function, recipe)
    warnings = _write(
        jobs,
        output,
        task,
        filler.finish,
        "fill",
        folder,
        overwrite,
        cluster,
        confidence,
        filler.start,
        depth,
    )
    written = f" and its confidence into {confidence}" if confidence else ""
    written += f", metric depth into {depth}" if depth else ""
    fallback = ""
    if method is None and filler.name == DEFAULT_WITHOUT_RIGHT:
        views = dict(zip(TREE_LAYOUTS, ("rightImg8bit/", "image_3/", "im1.png"), strict=True))
        missing = f"INPUT has no {views[tree_layout(input)]}" if folder else "no --right"
        fallback = f" ({missing}: the default, {DEFAULT_METHOD}, reads the right views)"
    warned = f"; {len(warnings)} warning(s) above, each naming its frame" if warnings else ""
    summary = (
        f"filled {len(jobs)} frame(s) with {filler.name} into {output}{written}{fallback}"
        f"{level_note}{warned}"
    )
    return Report(len(jobs), filler.name, output, summary)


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
    """
    left, output = Path(left), Path(output)
    right_view, raw_path, confidence_path, depth_path, calibration_path = (
        None if value is None else Path(value)
        for value in (right, raw, confidence, depth, calibration)
    )
    check_matcher(matcher, max_disparity)
    if method not in CLASSICAL_FILLS:
        raise DepthloopError(f"--method {method}: measure fills with a classical fill")
    folder = left.is_dir()
    depth_suffix = None if depth_path is None else _depth_suffix(depth_path, folder, depth_format)
    recipe: tuple = (method, None)
    if confidence_path is not None:
        table = CONFIDENCE_TABLE if confidence_table is None else Path(confidence_table)
        if not table.is_file():
            raise file_error(
                table,
                "missing: --confidence reads the expected-error table calibrate_confidence "
                "writes here; run dvc repro in the project, or pass --confidence-table PATH",
            )
        recipe = (method, None, "cpu", "nearest", None, "auto", table.resolve(), False)
    elif confidence_table is not None:
        raise file_error(Path(confidence_table), "given without --confidence; drop it")
    inputs = [left, right_view, calibration_path]
    if folder:
        if right_view is not None:
            raise file_error(right_view, "LEFT is a tree of pairs; give no RIGHT")
        if calibration_path is not None:
            raise file_error(calibration_path, "a tree's frames have their own calibration")
        jobs = _tree_jobs(left, splits, shard, False, True, True, "", None, depth_suffix)
        if format is not None and format != jobs[0].format:
            raise file_error(
                left, f"this tree's maps are written as {jobs[0].format}; drop --format"
            )
        suffix = None
    else:
        if right_view is None:
            raise file_error(left, "is one view; give LEFT RIGHT OUTPUT, or a tree of pairs")
        for view in (left, right_view):
            if not view.is_file():
                raise file_error(view, "missing; give the pair's left and right PNG views")
        _refuse_tree_options(left, shard, None)
        map_format = file_format(output, format) if format or output.suffix else None
        if map_format is None:
            raise file_error(output, "give the output map a suffix (.png, .pfm, .npy)")
        suffix = FORMATS[map_format].suffix
        if depth_path is not None and calibration_path is None:
            raise file_error(left, "--depth: the pair's depth needs its rig; pass --calibration")
        jobs = [Job(None, left, Path(), right_view, map_format, calibration_path, depth_path)]
    if depth_path is not None:
        _check_calibrations(jobs)
    check_output(output, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    for flag, side in (("confidence", confidence_path), ("raw", raw_path), ("depth", depth_path)):
        if side is None:
            continue
        others = ((output, "OUTPUT"), (confidence_path, "--confidence"), (raw_path, "--raw"))
        for other, name in others:
            if other is not None and other is not side:
                _check_confidence_output(side, other, flag, name)
        side_suffix = depth_suffix if side is depth_path else suffix
        check_output(side, inputs, overwrite=overwrite, folder=folder, suffix=side_suffix)
    start, finish = measure_parts(matcher, max_disparity, *recipe)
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


def _input_level(
    table: Path,
    name: str,
    jobs: list[Job],
    input: Path,
    folder: bool,
    splits: list[str] | None,
    maps: str | None = None,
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
    if folder:
        # the whole tree's frames, whatever the shard (every shard states the same level),
        # with their left views (a fill of the map alone reads none, its level does)
        try:
            jobs = _tree_jobs(input, splits, None, True, True, jobs[0].right is not None, maps=maps)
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


def predict_tree(
    input: str | Path,
    output: str | Path,
    loop_model: str | Path,
    *,
    splits: list[str] | None = None,
    shard: str | None = None,
    cluster: str | None = None,
    overwrite: bool = False,
    device: str = "auto",
) -> Report:
    """Predict disparity from the left RGB image of one PNG or of every frame of a Cityscapes
    tree with a loop checkpoint, written at each image's resolution, as ``depthloop predict``."""
    input, output, loop_model = Path(input), Path(output), Path(loop_model)
    check_shared_arguments(splits, shard, device, overwrite)
    check_input(input, "an RGB PNG", layouts=False)
    inputs = [input, loop_model]
    folder = input.is_dir()
    if folder:
        check_output(output, inputs, overwrite=overwrite, folder=True)
        jobs = _tree_jobs(input, splits, shard, disparity=False, rgb=True)
    else:
        _refuse_tree_options(input, shard, cluster)
        check_output(output, inputs, overwrite=overwrite, folder=False, suffix=".png")
        jobs = [Job(None, input, Path())]
    task = WorkerTask(predict_function, (loop_model, device))
    _write(jobs, output, task, task.function(), "predict", folder, overwrite, cluster)
    summary = f"predicted {len(jobs)} frame(s) into {output}"
    return Report(len(jobs), "loop", output, summary)


def export_checkpoint(
    checkpoint: str | Path,
    output: str | Path,
    *,
    width: int | None = None,
    height: int | None = None,
    overwrite: bool = False,
) -> Report:
    """Export a checkpoint to ONNX at ``width`` x ``height`` (default: its input size), checked
    against torch before it is written, as ``depthloop export-onnx``."""
    # imported here: onnx takes about a second to import, and fill / predict never need it
    from depthloop.network.export import export_onnx, load_exportable

    checkpoint, output = Path(checkpoint), Path(output)
    for flag, value in (("--width", width), ("--height", height)):
        if value is not None:
            checked(flag, positive_integer, value)
    if output.resolve() == checkpoint.resolve():
        raise file_error(output, "is the checkpoint itself; write somewhere else")
    if output.is_dir():
        raise file_error(output, "is a folder; give the path of the .onnx file to write")
    check_output(output, [checkpoint], overwrite=overwrite, folder=False, suffix=".onnx")
    loaded = load_exportable(checkpoint)
    width = loaded.input_size[0] if width is None else width
    height = loaded.input_size[1] if height is None else height
    difference = export_onnx(loaded, output, width, height, replace=overwrite)
    summary = (
        f"exported {loaded.kind} at {width}x{height} to {output} "
        f"(onnxruntime vs torch max difference {difference:.2g})"
    )
    return Report(1, loaded.kind, output, summary)
