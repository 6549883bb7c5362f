"""The ``depthloop`` command: fill holes, predict disparity and export ONNX, at native resolution.

Inputs are one PNG or a Cityscapes tree (``leftImg8bit/``, ``disparity/``); outputs use the
Cityscapes uint16 encoding and layout, and appear complete or not at all. ``fill`` runs any
filler of ``depthloop.fill.filler``: by default the background fill after the left-border band
is matched again from the right view (the best on real stereo frames; the plain background fill
where there is no right view), or the guided filler, the paper's networks, another classical
fill, with the same guarantees. A tree can be split with ``--shard I/N`` or filled on a Dask
cluster with ``--cluster ADDRESS`` (``depthloop.pipeline.frame_jobs``,
``depthloop.pipeline.cluster``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from depthloop.errors import DepthloopError, file_error, run_stage
from depthloop.fill.filler import (
    CLASSICAL_FILLS,
    Filler,
    make_filler,
)
from depthloop.fill.runtime import RUNTIMES
from depthloop.io.cityscapes import (
    SUFFIX,
)
from depthloop.io.outputs import check_output
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND
from depthloop.params import PARAMS_FILE, load_params
from depthloop.pipeline.cluster import (
    WorkerTask,
    fill_function,
    predict_function,
    write_jobs_on_cluster,
)
from depthloop.pipeline.frame_jobs import (
    FrameFunction,
    Job,
    parse_shard,
    shard_jobs,
    tree_jobs,
    write_jobs,
)

PROG = "depthloop"
DESCRIPTION = "Fill disparity holes, predict disparity and export ONNX, at native resolution."
RESIZE_MODES = ("nearest", "linear")
# --method -> the checkpoint kind it needs and where the pipeline writes it (run from the repo;
# <default> and <final> are params.yaml's guided.default and loop.final, as in dvc.yaml)
NETWORK_METHODS = {
    "guided": (GUIDED_KIND, "models/guided/{default}.pt"),
    "completion": (COMPLETION_KIND, "models/completion.pt"),
    "loop": (LOOP_KIND, "models/unet_{final}.pt"),
}
# without a params.yaml in the working folder (the command run outside the project): the
# values of the project's own params.yaml
FALLBACK_DEFAULT, FALLBACK_FINAL = "gt", 5
METHODS = (*NETWORK_METHODS, *CLASSICAL_FILLS)
# the fill with the lowest hole error on the real stereo frames of evaluate_real (README), and
# on every other test set too; it reads the right view (rightImg8bit/, or --right)
DEFAULT_METHOD = "stereo_background"
# the default where there is no right view: the best fill of the disparity map alone there
DEFAULT_WITHOUT_RIGHT = "background"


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


def has_right_views(args: argparse.Namespace) -> bool:
    """Whether INPUT comes with right views: a tree's ``rightImg8bit/``, a file's ``--right``."""
    return (args.input / "rightImg8bit").is_dir() if args.input.is_dir() else args.right is not None


def default_method(args: argparse.Namespace) -> str:
    """``DEFAULT_METHOD``, or ``DEFAULT_WITHOUT_RIGHT`` where INPUT has no right views."""
    return DEFAULT_METHOD if has_right_views(args) else DEFAULT_WITHOUT_RIGHT


def filler_recipe(args: argparse.Namespace) -> tuple[tuple, Path | None]:
    """The ``make_filler`` arguments of the filler ``fill`` runs, and its checkpoint (None for
    a classical fill).

    ``--model`` runs whatever network its checkpoint holds (``--method`` names which kind it
    must be, if given); ``--loop-model`` a loop checkpoint; otherwise ``--method`` (default
    ``default_method``), a network with the checkpoint the pipeline writes for it.
    """
    method = args.method
    if method is None and args.model is None and args.loop_model is None:
        method = default_method(args)
    network = (args.device, args.resize)
    if args.loop_model is not None:
        if method not in (None, "loop"):
            raise DepthloopError(f"--loop-model runs the loop model; drop --method {method}")
        return ("loop", args.loop_model, *network, LOOP_KIND, args.runtime), args.loop_model
    if method in CLASSICAL_FILLS:
        if args.model is not None:
            raise file_error(args.model, f"--method {method} is a classical fill; drop --model")
        return (method, None), None
    if args.model is not None:
        kind = None if method is None else NETWORK_METHODS[method][0]
        return (method, args.model, *network, kind, args.runtime), args.model
    kind = NETWORK_METHODS[method][0]
    checkpoint, source = default_checkpoint(method)
    if not checkpoint.is_file():
        raise file_error(
            checkpoint,
            f"missing: --method {method} reads the checkpoint the pipeline "
            f"writes here ({source}); run dvc repro in the project, or pass --model PATH",
        )
    return (method, checkpoint, *network, kind, args.runtime), checkpoint


def pick_filler(args: argparse.Namespace) -> tuple[Filler, Path | None]:
    """The filler ``fill`` runs (``filler_recipe``), and its checkpoint."""
    recipe, checkpoint = filler_recipe(args)
    return make_filler(*recipe), checkpoint


def refuse_tree_flags(args: argparse.Namespace) -> None:
    """``--shard`` and ``--cluster`` split a tree: refused for a single INPUT file."""
    for flag, value in (("--shard", args.shard), ("--cluster", args.cluster)):
        if value is not None:
            raise file_error(args.input, f"{flag} splits a tree; INPUT is one file")


def command_jobs(
    args: argparse.Namespace, disparity: bool, rgb: bool, right: bool = False
) -> list[Job]:
    """The jobs of a tree INPUT, or of its ``--shard``."""
    jobs = tree_jobs(args.input, args.splits, disparity=disparity, rgb=rgb, right=right)
    return jobs if args.shard is None else shard_jobs(jobs, *parse_shard(args.shard))


def write_command_jobs(
    args: argparse.Namespace,
    jobs: list[Job],
    task: WorkerTask,
    fn: FrameFunction,
    description: str,
    folder: bool,
    confidence: Path | None = None,
    start: Callable[..., tuple] | None = None,
) -> None:
    """``write_jobs`` here (``fn(start(...))`` when given ``start``), or on the Dask cluster
    at ``--cluster`` (``task`` rebuilds the whole frame function on each worker)."""
    if args.cluster is None:
        write_jobs(jobs, args.output, fn, description, folder, args.overwrite, confidence, start)
    else:
        write_jobs_on_cluster(args.cluster, jobs, args.output, task, args.overwrite, confidence)


def fill_command(args: argparse.Namespace) -> str:
    recipe, checkpoint = filler_recipe(args)
    filler = make_filler(*recipe)
    if args.rgb is not None and not filler.needs_rgb:
        raise file_error(
            args.rgb,
            f"given with --rgb, but the {filler.name} filler does not read RGB; drop --rgb",
        )
    if args.confidence is not None and not filler.gives_confidence:
        raise file_error(
            args.confidence,
            f"--confidence: the {filler.name} filler gives no confidence (the guided one does)",
        )
    if args.right is not None and not (filler.needs_right or filler.reads_right):
        raise file_error(
            args.right,
            f"given with --right, but the {filler.name} filler does not read the right view; "
            "drop --right",
        )
    inputs = [args.input, checkpoint, args.rgb, args.right]
    folder = args.input.is_dir()
    suffix = None if folder else ".png"
    if folder:
        for flag, value, kind in (
            ("--rgb", args.rgb, "leftImg8bit"),
            ("--right", args.right, "rightImg8bit"),
        ):
            if value is not None:
                raise file_error(value, f"{flag} is for one disparity file; a tree has {kind}/")
        # a filler that reads the right view when there is one (guided) reads the tree's
        right = filler.needs_right or (filler.reads_right and has_right_views(args))
        jobs = command_jobs(args, disparity=True, rgb=filler.needs_rgb, right=right)
    else:
        if not args.input.is_file():
            raise file_error(
                args.input, "missing; check the path (a disparity PNG or a Cityscapes root)"
            )
        if filler.needs_rgb and args.rgb is None:
            raise file_error(
                args.input, f"the {filler.name} filler reads the RGB image; pass --rgb PATH"
            )
        if filler.needs_right and args.right is None:
            raise file_error(
                args.input, f"the {filler.name} filler reads the right view; pass --right PATH"
            )
        refuse_tree_flags(args)
        jobs = [Job(args.input, args.rgb, Path(), args.right)]
    check_output(args.output, inputs, overwrite=args.overwrite, folder=folder, suffix=suffix)
    if args.confidence is not None:
        outputs = [*inputs, args.output]
        check_output(
            args.confidence, outputs, overwrite=args.overwrite, folder=folder, suffix=suffix
        )
    task = WorkerTask(fill_function, recipe)
    write_command_jobs(
        args, jobs, task, filler.finish, "fill", folder, args.confidence, filler.start
    )
    confidence = f" and its confidence into {args.confidence}" if args.confidence else ""
    fallback = ""
    if args.method is None and filler.name == DEFAULT_WITHOUT_RIGHT:
        missing = "INPUT has no rightImg8bit/" if folder else "no --right"
        fallback = f" ({missing}: the default, {DEFAULT_METHOD}, reads the right views)"
    return (
        f"filled {len(jobs)} frame(s) with {filler.name} into {args.output}{confidence}{fallback}"
    )


def predict_command(args: argparse.Namespace) -> str:
    inputs = [args.input, args.loop_model]
    folder = args.input.is_dir()
    if folder:
        check_output(args.output, inputs, overwrite=args.overwrite, folder=True)
        jobs = command_jobs(args, disparity=False, rgb=True)
    else:
        if not args.input.is_file():
            raise file_error(
                args.input, "missing; check the path (an RGB PNG or a Cityscapes root)"
            )
        refuse_tree_flags(args)
        check_output(args.output, inputs, overwrite=args.overwrite, folder=False, suffix=".png")
        jobs = [Job(None, args.input, Path())]
    task = WorkerTask(predict_function, (args.loop_model, args.device))
    write_command_jobs(args, jobs, task, task.function(), "predict", folder)
    return f"predicted {len(jobs)} frame(s) into {args.output}"


def export_command(args: argparse.Namespace) -> str:
    # imported here: onnx takes about a second to import, and fill / predict never need it
    from depthloop.network.export import export_onnx, load_exportable

    if args.output.resolve() == args.checkpoint.resolve():
        raise file_error(args.output, "is the checkpoint itself; write somewhere else")
    if args.output.is_dir():
        raise file_error(args.output, "is a folder; give the path of the .onnx file to write")
    check_output(
        args.output, [args.checkpoint], overwrite=args.overwrite, folder=False, suffix=".onnx"
    )
    loaded = load_exportable(args.checkpoint)
    width = args.width or loaded.input_size[0]
    height = args.height or loaded.input_size[1]
    difference = export_onnx(loaded, args.output, width, height, replace=args.overwrite)
    return (
        f"exported {loaded.kind} at {width}x{height} to {args.output} "
        f"(onnxruntime vs torch max difference {difference:.2g})"
    )


def _path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("empty path (an unset shell variable?)")
    return Path(text)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sub: argparse.ArgumentParser, tree_kind: str) -> None:
        sub.add_argument(
            "--splits",
            nargs="+",
            help=f"splits of a tree to process (default: every folder in {tree_kind}/)",
        )
        sub.add_argument("--overwrite", action="store_true", help="replace an existing OUTPUT")
        sub.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
        sub.add_argument(
            "--shard",
            metavar="I/N",
            help="process shard I of N of a tree (0 <= I < N; frames I, I+N, ... in sorted "
            "order): one per array job of a scheduler, each with its own OUTPUT",
        )
        sub.add_argument(
            "--cluster",
            metavar="ADDRESS",
            help="process a tree on the Dask scheduler at ADDRESS (e.g. tcp://host:8786; "
            "pip install 'depthloop[cluster]'); INPUT and OUTPUT on a file system every "
            "worker sees",
        )

    fill = commands.add_parser(
        "fill",
        help="fill the holes of disparity maps",
        description="Fill disparity holes at the input's resolution; measured pixels stay exact.",
    )
    fill.add_argument("input", type=_path, metavar="INPUT", help="disparity PNG or Cityscapes root")
    fill.add_argument(
        "output",
        type=_path,
        metavar="OUTPUT",
        help=f"PNG for one file; for a tree, a root receiving disparity/.../*{SUFFIX['disparity']}",
    )
    fill.add_argument(
        "--method",
        choices=METHODS,
        help=f"how to fill (default {DEFAULT_METHOD}; with --model, the kind it must hold): "
        + "; ".join(
            f"{name}: " + path.format(default="<guided.default>", final="<loop.final>")
            for name, (_, path) in NETWORK_METHODS.items()
        )
        + "; the rest are classical fills",
    )
    network = fill.add_mutually_exclusive_group()
    network.add_argument("--model", type=_path, help="a guided, completion or loop checkpoint")
    network.add_argument("--loop-model", type=_path, help="loop checkpoint (predict, then fill)")
    fill.add_argument(
        "--confidence",
        type=_path,
        help="also write the per-pixel confidence (guided filler): a PNG for one file, a root "
        "for a tree (same layout as OUTPUT); uint16, 65535 = 1 = measured",
    )
    fill.add_argument("--rgb", type=_path, help="left RGB image of a single INPUT file")
    fill.add_argument(
        "--right", type=_path, help="right RGB image of a single INPUT file (stereo_background)"
    )
    fill.add_argument(
        "--resize",
        choices=RESIZE_MODES,
        default="nearest",
        help="how disparity is shrunk to the model size (nearest, as prepare does by default)",
    )
    fill.add_argument(
        "--runtime",
        choices=RUNTIMES,
        default="auto",
        help="runs the guided filler's network (auto: onnxruntime on CPU, torch on CUDA)",
    )
    common(fill, "leftImg8bit")
    fill.set_defaults(run=fill_command)

    predict = commands.add_parser(
        "predict",
        help="predict disparity from RGB",
        description="Predict disparity from left RGB images, written at their resolution.",
    )
    predict.add_argument(
        "input", type=_path, metavar="RGB_INPUT", help="RGB PNG or Cityscapes root"
    )
    predict.add_argument("output", type=_path, metavar="OUTPUT", help="PNG, or a root for a tree")
    predict.add_argument("--loop-model", type=_path, required=True, help="loop checkpoint")
    common(predict, "leftImg8bit")
    predict.set_defaults(run=predict_command)

    export = commands.add_parser(
        "export-onnx",
        help="export a checkpoint to ONNX",
        description="Export a checkpoint to ONNX at a fixed image size (dynamic batch), "
        "checked against torch within 1e-4 before it is written.",
    )
    export.add_argument("checkpoint", type=_path, metavar="CHECKPOINT")
    export.add_argument("output", type=_path, metavar="OUTPUT.onnx")
    export.add_argument("--width", type=_positive, help="default: the checkpoint's input width")
    export.add_argument("--height", type=_positive, help="default: the checkpoint's input height")
    export.add_argument("--overwrite", action="store_true", help="replace an existing OUTPUT")
    export.set_defaults(run=export_command)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Run one ``depthloop`` command; a bad input exits 2 with ``depthloop: error: ...``."""
    args = build_parser().parse_args(argv)
    run_stage(PROG, lambda: print(f"{PROG}: {args.run(args)}"))


if __name__ == "__main__":
    main()
