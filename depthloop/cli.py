"""The ``depthloop`` command: fill holes, predict disparity and export ONNX, at native resolution.

Inputs are one PNG or a Cityscapes tree (``leftImg8bit/``, ``disparity/``); outputs use the
Cityscapes uint16 encoding and layout, and appear complete or not at all. ``fill`` runs any
filler of ``depthloop.fill.filler``: the background fill by default (the best on real stereo
frames), the guided filler, the paper's networks, or another classical fill, with the same
guarantees.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from depthloop.device import pick_device
from depthloop.errors import DepthloopError, Incomplete, file_error, run_stage
from depthloop.fill.filler import (
    CLASSICAL_FILLS,
    Filler,
    NoMeasuredPixel,
    classical_filler,
    encode_confidence,
    load_filler,
)
from depthloop.fill.inference import predict_native
from depthloop.io.cityscapes import (
    SUFFIX,
    discover_frames,
    frame_path,
    is_hidden,
    read_disparity,
    read_rgb,
    write_png,
)
from depthloop.io.outputs import atomic_dir, atomic_file, check_output
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND, load_checkpoint
from depthloop.params import PARAMS_FILE, load_params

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
# the fill with the lowest hole error on the real stereo frames of evaluate_real (README); the
# guided filler wins on the embedded renders only, so it is a choice, not the default
DEFAULT_METHOD = "background"


@dataclass(frozen=True)
class Job:
    """One frame to process: its input files and its output path relative to the output."""

    disparity: Path | None
    rgb: Path | None
    output: Path


def read_inputs(job: Job) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Read a job's disparity codes and RGB image; their sizes must agree."""
    codes = None if job.disparity is None else read_disparity(job.disparity)
    rgb = None if job.rgb is None else read_rgb(job.rgb)
    if codes is not None and rgb is not None and rgb.shape[:2] != codes.shape:
        raise file_error(
            job.disparity,
            f"size {codes.shape[1]}x{codes.shape[0]} does not match its RGB image {job.rgb} "
            f"({rgb.shape[1]}x{rgb.shape[0]})",
        )
    return codes, rgb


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


def tree_jobs(root: Path, splits: list[str] | None, disparity: bool, rgb: bool) -> list[Job]:
    """One job per frame of a Cityscapes tree; every frame must have the files it needs."""
    kinds = ("disparity",) * disparity + ("leftImg8bit",) * rgb
    twice = sorted({split for split in splits or [] if splits.count(split) > 1})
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
        )
        for frame in frames
    ]


def run_jobs(
    jobs: list[Job],
    output: Path,
    fn,
    description: str,
    folder: bool,
    replace: bool,
    confidence: Path | None = None,
):
    """Write ``fn(codes, rgb)`` of each job under the ``output`` folder, or of the one job to the
    ``output`` file, atomically: an error leaves no output. ``fn`` returns codes or a
    ``FilledFrame``; with ``confidence``, its confidence goes to the same relative path there.
    ``replace``: an existing output (for a folder, one depthloop wrote) may be replaced;
    otherwise the run fails and keeps it. A frame of a tree with no measured pixel is skipped:
    the others are written, then ``Incomplete`` names the skipped ones."""
    with contextlib.ExitStack() as stack:
        if not folder:
            tmp = stack.enter_context(atomic_file(output, replace=replace))
            confidence_tmp = (
                None
                if confidence is None
                else stack.enter_context(atomic_file(confidence, replace=replace))
            )
            (job,) = jobs
            try:
                result = fn(*read_inputs(job))
            except NoMeasuredPixel as error:
                raise file_error(job.disparity, f"{error}; give a map with measurements") from None
            _write_frame(result, tmp, confidence_tmp)
            return
        tmp = stack.enter_context(atomic_dir(output, replace=replace, marker=True))
        confidence_tmp = (
            None
            if confidence is None
            else stack.enter_context(atomic_dir(confidence, replace=replace, marker=True))
        )
        skipped = []
        for job in tqdm(jobs, desc=description, unit="frame"):
            try:
                result = fn(*read_inputs(job))
            except NoMeasuredPixel:
                skipped.append(job.disparity)
                continue
            _write_frame(
                result,
                tmp / job.output,
                None if confidence_tmp is None else confidence_tmp / job.output,
            )
        expected = len(jobs) - len(skipped)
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


def _write_frame(result, path: Path, confidence_path: Path | None) -> None:
    """Write a frame's codes (or a ``FilledFrame``'s) and, when asked, its confidence."""
    write_png(path, getattr(result, "disparity", result))
    if confidence_path is not None:
        write_png(confidence_path, encode_confidence(result.confidence))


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


def pick_filler(args: argparse.Namespace) -> tuple[Filler, Path | None]:
    """The filler ``fill`` runs, and its checkpoint (None for a classical fill).

    ``--model`` runs whatever network its checkpoint holds (``--method`` names which kind it
    must be, if given); ``--loop-model`` a loop checkpoint; otherwise ``--method`` (default
    ``DEFAULT_METHOD``), a network with the checkpoint the pipeline writes for it.
    """
    method = args.method
    if method is None and args.model is None and args.loop_model is None:
        method = DEFAULT_METHOD
    if args.loop_model is not None:
        if method not in (None, "loop"):
            raise DepthloopError(f"--loop-model runs the loop model; drop --method {method}")
        return load_filler(args.loop_model, args.device, args.resize, LOOP_KIND), args.loop_model
    if method in CLASSICAL_FILLS:
        if args.model is not None:
            raise file_error(args.model, f"--method {method} is a classical fill; drop --model")
        return classical_filler(method), None
    if args.model is not None:
        kind = None if method is None else NETWORK_METHODS[method][0]
        return load_filler(args.model, args.device, args.resize, kind), args.model
    kind = NETWORK_METHODS[method][0]
    checkpoint, source = default_checkpoint(method)
    if not checkpoint.is_file():
        raise file_error(
            checkpoint,
            f"missing: --method {method} reads the checkpoint the pipeline "
            f"writes here ({source}); run dvc repro in the project, or pass --model PATH",
        )
    return load_filler(checkpoint, args.device, args.resize, kind), checkpoint


def fill_command(args: argparse.Namespace) -> str:
    filler, checkpoint = pick_filler(args)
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
    inputs = [args.input, checkpoint, args.rgb]
    folder = args.input.is_dir()
    suffix = None if folder else ".png"
    if folder:
        if args.rgb is not None:
            raise file_error(args.rgb, "--rgb is for one disparity file; a tree has leftImg8bit/")
        jobs = tree_jobs(args.input, args.splits, disparity=True, rgb=filler.needs_rgb)
    else:
        if not args.input.is_file():
            raise file_error(
                args.input, "missing; check the path (a disparity PNG or a Cityscapes root)"
            )
        if filler.needs_rgb and args.rgb is None:
            raise file_error(
                args.input, f"the {filler.name} filler reads the RGB image; pass --rgb PATH"
            )
        jobs = [Job(args.input, args.rgb, Path())]
    check_output(args.output, inputs, overwrite=args.overwrite, folder=folder, suffix=suffix)
    if args.confidence is not None:
        outputs = [*inputs, args.output]
        check_output(
            args.confidence, outputs, overwrite=args.overwrite, folder=folder, suffix=suffix
        )
    run_jobs(
        jobs,
        args.output,
        filler.fill,
        "fill",
        folder=folder,
        replace=args.overwrite,
        confidence=args.confidence,
    )
    confidence = f" and its confidence into {args.confidence}" if args.confidence else ""
    return f"filled {len(jobs)} frame(s) with {filler.name} into {args.output}{confidence}"


def predict_command(args: argparse.Namespace) -> str:
    inputs = [args.input, args.loop_model]
    folder = args.input.is_dir()
    if folder:
        check_output(args.output, inputs, overwrite=args.overwrite, folder=True)
        jobs = tree_jobs(args.input, args.splits, disparity=False, rgb=True)
    else:
        if not args.input.is_file():
            raise file_error(
                args.input, "missing; check the path (an RGB PNG or a Cityscapes root)"
            )
        check_output(args.output, inputs, overwrite=args.overwrite, folder=False, suffix=".png")
        jobs = [Job(None, args.input, Path())]
    loaded = load_checkpoint(args.loop_model, LOOP_KIND)
    device = pick_device(args.device, "--device")
    run_jobs(
        jobs,
        args.output,
        lambda _, rgb: predict_native(loaded, None, rgb, device),
        "predict",
        folder=folder,
        replace=args.overwrite,
    )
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
        "--resize",
        choices=RESIZE_MODES,
        default="nearest",
        help="how disparity is shrunk to the model size (nearest, as prepare does by default)",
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
