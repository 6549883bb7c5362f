"""``depthloop fill`` as one call: fill one disparity map or a whole tree with any filler.

``fill_tree`` fills one map (Cityscapes PNG, KITTI PNG, PFM, ``.npy``) or a Cityscapes, KITTI
or Middlebury tree with a classical fill, the paper's networks or the guided filler, with the
command's guards (``depthloop.command.inputs``) and atomic output, in the input's own format.

    from depthloop import fill_tree

    report = fill_tree("cityscapes", "filled")  # stereo_background where there are right views
    print(report.summary)
"""

from __future__ import annotations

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
from depthloop.command.fillers import make_filler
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
from depthloop.fill.filler import CLASSICAL_FILLS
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
    depth_suffix = None if depth is None else depth_file_suffix(depth, folder, depth_format)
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
        jobs = input_jobs(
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
        refuse_tree_options(input, shard, cluster)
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
        check_calibrations(jobs)
    check_output(output, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    if confidence is not None:
        check_apart(confidence, output)
        check_output(confidence, inputs, overwrite=overwrite, folder=folder, suffix=suffix)
    if depth is not None:
        for other, name in ((output, "OUTPUT"), (confidence, "--confidence")):
            if other is not None:
                check_apart(depth, other, "depth", name)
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
    warnings = write_frames(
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
            jobs = input_jobs(input, splits, None, True, True, jobs[0].right is not None, maps=maps)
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
