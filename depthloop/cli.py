"""The ``depthloop`` command: fill holes, predict disparity, export ONNX, adapt the guided filler.

Each command parses its arguments and makes one library call of
``depthloop.pipeline.commands`` (``fill_tree``, ``predict_tree``, ``export_checkpoint``,
``adapt_tree``), which
a Python user makes the same way; the guards, ``--shard``, ``--cluster``, the pipelined reading
and writing and the atomic commit all live there. Inputs are one PNG or a Cityscapes tree
(``leftImg8bit/``, ``disparity/``); outputs use the Cityscapes uint16 encoding and layout, and
appear complete or not at all.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TypeVar

from depthloop.errors import run_stage
from depthloop.fill.runtime import RUNTIMES
from depthloop.io.cityscapes import SUFFIX
from depthloop.pipeline.arguments import (
    DEVICES,
    RESIZE_MODES,
    parse_positive_integer,
    parse_positive_number,
)
from depthloop.pipeline.commands import (
    DEFAULT_METHOD,
    METHODS,
    NETWORK_METHODS,
    adapt_tree,
    export_checkpoint,
    fill_tree,
    predict_tree,
)

T = TypeVar("T")

PROG = "depthloop"
DESCRIPTION = "Fill disparity holes, predict disparity and export ONNX, at native resolution."
# options whose value may start with "-" (a negative shard index): argparse would read it as
# an option of its own; given as --FLAG=VALUE, the value reaches the library's own message
VALUE_OPTIONS = ("--shard",)


def package_version() -> str:
    """The installed package's version, from its metadata (pyproject.toml is its one source)."""
    try:
        return version(PROG)
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed: pip install -e .)"


def fill_command(args: argparse.Namespace) -> str:
    return fill_tree(
        args.input,
        args.output,
        method=args.method,
        model=args.model,
        loop_model=args.loop_model,
        rgb=args.rgb,
        right=args.right,
        confidence=args.confidence,
        splits=args.splits,
        shard=args.shard,
        cluster=args.cluster,
        overwrite=args.overwrite,
        device=args.device,
        resize=args.resize,
        runtime=args.runtime,
        confidence_table=args.confidence_table,
        gated=args.gated,
        confidence_level=args.confidence_level,
    ).summary


def predict_command(args: argparse.Namespace) -> str:
    return predict_tree(
        args.input,
        args.output,
        args.loop_model,
        splits=args.splits,
        shard=args.shard,
        cluster=args.cluster,
        overwrite=args.overwrite,
        device=args.device,
    ).summary


def export_command(args: argparse.Namespace) -> str:
    return export_checkpoint(
        args.checkpoint,
        args.output,
        width=args.width,
        height=args.height,
        overwrite=args.overwrite,
    ).summary


def adapt_command(args: argparse.Namespace) -> str:
    return adapt_tree(
        args.tree,
        args.model,
        from_checkpoint=args.from_checkpoint,
        epochs=args.epochs,
        steps_per_epoch=args.steps_per_epoch,
        splits=args.splits,
        overwrite=args.overwrite,
        device=args.device,
        seed=args.seed,
    ).summary


def _path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("empty path (an unset shell variable?)")
    return Path(text)


def _argument_type(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type of the library's ``parse`` (``depthloop.pipeline.arguments``): its
    message is the one the API raises for the same value."""

    def parsed(text: str) -> T:
        try:
            return parse(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    return parsed


_positive = _argument_type(parse_positive_integer)
_positive_float = _argument_type(parse_positive_number)


def _joined_values(argv: list[str]) -> list[str]:
    """``argv`` with each ``VALUE_OPTIONS`` flag joined to its value (``--shard=-1/2``)."""
    joined: list[str] = []
    index = 0
    while index < len(argv):
        if argv[index] in VALUE_OPTIONS and index + 1 < len(argv):
            joined.append(f"{argv[index]}={argv[index + 1]}")
            index += 2
            continue
        joined.append(argv[index])
        index += 1
    return joined


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"{PROG} {package_version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sub: argparse.ArgumentParser, tree_kind: str) -> None:
        sub.add_argument(
            "--splits",
            nargs="+",
            help=f"splits of a tree to process (default: every folder in {tree_kind}/)",
        )
        sub.add_argument("--overwrite", action="store_true", help="replace an existing OUTPUT")
        sub.add_argument("--device", choices=DEVICES, default="auto")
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
            "pip install -e .[cluster]); INPUT and OUTPUT on a file system every "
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
        help="also write the per-pixel confidence 1 / (1 + expected |error| px) (a classical "
        "fill's from --confidence-table; the guided filler's calibrated by it): a PNG for one "
        "file, a root for a tree (same layout as OUTPUT); uint16, 65535 = 1 = measured",
    )
    fill.add_argument(
        "--confidence-table",
        type=_path,
        help="the expected-error table calibrate_confidence writes (default "
        "models/confidence.json): read by --confidence and --gated",
    )
    fill.add_argument(
        "--confidence-level",
        type=_positive_float,
        help="state the table's expected errors at this multiple of its calibration frames' "
        "(1: as calibrated); default: the input's own level, measured on up to 16 of its frames "
        "(their measured pixels hidden like their holes, filled by the table's fill)",
    )
    fill.add_argument(
        "--gated",
        action="store_true",
        help="with the guided filler: keep the default fill's value wherever its expected "
        "error (models/confidence.json) is below the guided filler's",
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

    adapt = commands.add_parser(
        "adapt",
        help="fit the guided filler to a tree of your own frames (no ground truth needed)",
        description="Fit the guided filler on a Cityscapes tree's own measured pixels, hidden "
        "like its own holes, and its right views where there; MODEL.pt is written after "
        "every epoch (an interrupt leaves the last good one). Fill with --model MODEL.pt.",
    )
    adapt.add_argument("tree", type=_path, metavar="TREE", help="Cityscapes root (leftImg8bit/)")
    adapt.add_argument("model", type=_path, metavar="MODEL.pt", help="checkpoint to write")
    adapt.add_argument(
        "--from",
        dest="from_checkpoint",
        type=_path,
        metavar="CKPT",
        help="guided checkpoint to start from (e.g. models/guided/gt.pt; default: a fresh network)",
    )
    adapt.add_argument("--epochs", type=_positive, help="passes over the tree (default 2)")
    adapt.add_argument(
        "--steps-per-epoch",
        type=_positive,
        help="at least this many batches per epoch (default 25)",
    )
    adapt.add_argument("--seed", type=int, default=0, help="crops, hiding and fresh weights")
    adapt.add_argument(
        "--splits", nargs="+", help="splits of TREE to learn from (default: every folder)"
    )
    adapt.add_argument("--overwrite", action="store_true", help="replace an existing MODEL.pt")
    adapt.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    adapt.set_defaults(run=adapt_command)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Run one ``depthloop`` command; a bad input exits 2 with ``depthloop: error: ...``."""
    args = build_parser().parse_args(_joined_values(sys.argv[1:] if argv is None else argv))
    run_stage(PROG, lambda: print(f"{PROG}: {args.run(args)}"))


if __name__ == "__main__":
    main()
