"""The ``depthloop`` command: fill holes, predict disparity, export ONNX.

Each command parses its arguments and makes one library call of ``depthloop.command``
(``fill_tree``, ``measure_tree``, ``predict_tree``, ``export_checkpoint``), which a Python user
makes the same way; the guards, ``--shard``, ``--cluster``, the pipelined reading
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

from depthloop.command.arguments import (
    DEVICES,
    RESIZE_MODES,
    parse_positive_integer,
    parse_positive_number,
)
from depthloop.command.export import export_checkpoint
from depthloop.command.fill import DEFAULT_METHOD, METHODS, NETWORK_METHODS, fill_tree
from depthloop.command.measure import DEFAULT_MAX_DISPARITY, MATCHER_NAMES, measure_tree
from depthloop.command.predict import predict_tree
from depthloop.errors import DepthloopError, run_stage
from depthloop.fill.runtime import RUNTIMES
from depthloop.io.formats import FORMAT_NAMES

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
        format=args.format,
        maps=args.maps,
        depth=args.depth,
        depth_format=args.depth_format,
        calibration=args.calibration,
    ).summary


def measure_command(args: argparse.Namespace) -> str:
    if len(args.paths) not in (2, 3):
        raise DepthloopError(
            "measure takes LEFT RIGHT OUTPUT (one pair) or TREE OUTPUT (a tree of pairs), "
            f"got {len(args.paths)} path(s)"
        )
    left, *right, output = args.paths
    return measure_tree(
        left,
        right[0] if right else None,
        output,
        matcher=args.matcher,
        max_disparity=args.max_disparity,
        method=args.method,
        format=args.format,
        raw=args.raw,
        confidence=args.confidence,
        confidence_table=args.confidence_table,
        depth=args.depth,
        depth_format=args.depth_format,
        calibration=args.calibration,
        splits=args.splits,
        shard=args.shard,
        overwrite=args.overwrite,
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


def _path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("empty path (an unset shell variable?)")
    return Path(text)


def _argument_type(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type of the library's ``parse`` (``depthloop.command.arguments``): its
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


def _tree_options(sub: argparse.ArgumentParser, tree_kind: str) -> None:
    """The options of a command over a tree: its splits, shards, cluster, device, overwrite."""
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


def _add_fill(commands: argparse._SubParsersAction) -> None:
    """The ``fill`` subcommand's arguments."""
    fill = commands.add_parser(
        "fill",
        help="fill the holes of disparity maps",
        description="Fill disparity holes at the input's resolution; measured pixels stay exact.",
    )
    fill.add_argument(
        "input",
        type=_path,
        metavar="INPUT",
        help="one disparity map (a Cityscapes PNG, a KITTI PNG with --format kitti, .pfm, .npy) "
        "or a tree: Cityscapes (leftImg8bit/), KITTI (image_2/), a Middlebury scene (im0.png) "
        "or a folder of scenes; docs/formats.md",
    )
    fill.add_argument(
        "output",
        type=_path,
        metavar="OUTPUT",
        help="a file of the input's format for one map; for a tree, a root receiving the maps "
        "in the input's layout and format",
    )
    fill.add_argument(
        "--format",
        choices=FORMAT_NAMES,
        help="the encoding of a single INPUT map (default: told by its suffix; a .png is "
        "cityscapes, 256 d + 1; kitti is 256 d)",
    )
    fill.add_argument(
        "--maps",
        metavar="NAME",
        help="a KITTI tree's maps folder (default disp_occ_0, else disp_noc_0) or each "
        "Middlebury scene's map file (default disp0.pfm)",
    )
    fill.add_argument(
        "--depth",
        type=_path,
        metavar="DEPTH",
        help="also write metric depth from each frame's calibration: a .npy (float32 metres) "
        "or .png (uint16 millimetres, 0 none) for one map, a root for a tree",
    )
    fill.add_argument(
        "--depth-format",
        choices=("npy", "png"),
        help="a tree's depth files: npy (float32 metres, default) or png (uint16 millimetres)",
    )
    fill.add_argument(
        "--calibration",
        type=_path,
        help="the rig of one INPUT map for --depth: a Cityscapes camera JSON, a KITTI "
        "calib_cam_to_cam.txt or a Middlebury calib.txt",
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
    _tree_options(fill, "leftImg8bit")
    fill.set_defaults(run=fill_command)


def _add_measure(commands: argparse._SubParsersAction) -> None:
    """The ``measure`` subcommand's arguments."""
    measure = commands.add_parser(
        "measure",
        help="measure disparity from stereo pairs, then fill its holes",
        description="Match rectified stereo pairs (the project's SGBM, block matching or 8-path "
        "SGBM), fill the matcher's holes with the default fill on the pair's own views, and "
        "write the map in the chosen format (docs/formats.md).",
    )
    measure.add_argument(
        "paths",
        nargs="+",
        type=_path,
        metavar="PATH",
        help="LEFT RIGHT OUTPUT for one pair (PNG views; OUTPUT .png, .pfm or .npy), or TREE "
        "OUTPUT for a tree of pairs (Cityscapes, KITTI or Middlebury layout, kept in OUTPUT)",
    )
    measure.add_argument(
        "--matcher",
        choices=tuple(MATCHER_NAMES),
        default="sgbm",
        help="sgbm: the project's 5-path StereoSGBM and texture test; bm: block matching; "
        "sgbm8: StereoSGBM's 8-path mode",
    )
    measure.add_argument(
        "--max-disparity",
        type=_positive,
        default=DEFAULT_MAX_DISPARITY,
        help=f"search range in px, a multiple of 16 (default {DEFAULT_MAX_DISPARITY})",
    )
    measure.add_argument(
        "--method",
        choices=METHODS[len(NETWORK_METHODS) :],
        default=DEFAULT_METHOD,
        help=f"the fill of the matcher's holes (default {DEFAULT_METHOD})",
    )
    measure.add_argument(
        "--format", choices=FORMAT_NAMES, help="one pair's output encoding (default: its suffix)"
    )
    measure.add_argument("--raw", type=_path, help="also keep the matcher's own map, holes and all")
    measure.add_argument(
        "--confidence", type=_path, help="also write the fill's confidence, as fill does"
    )
    measure.add_argument(
        "--confidence-table", type=_path, help="the table --confidence reads, as fill's"
    )
    measure.add_argument("--depth", type=_path, help="also write metric depth, as fill does")
    measure.add_argument("--depth-format", choices=("npy", "png"), help="a tree's depth files")
    measure.add_argument("--calibration", type=_path, help="one pair's rig, for --depth")
    measure.add_argument(
        "--splits", nargs="+", help="splits of a Cityscapes tree (default: every one)"
    )
    measure.add_argument("--shard", metavar="I/N", help="process shard I of N of a tree")
    measure.add_argument("--overwrite", action="store_true", help="replace an existing OUTPUT")
    measure.set_defaults(run=measure_command)


def _add_predict(commands: argparse._SubParsersAction) -> None:
    """The ``predict`` subcommand's arguments."""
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
    _tree_options(predict, "leftImg8bit")
    predict.set_defaults(run=predict_command)


def _add_export(commands: argparse._SubParsersAction) -> None:
    """The ``export-onnx`` subcommand's arguments."""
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


def build_parser() -> argparse.ArgumentParser:
    """The ``depthloop`` command's parser: one subcommand per library call."""
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"{PROG} {package_version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_fill, _add_measure, _add_predict, _add_export):
        add(commands)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Run one ``depthloop`` command; a bad input exits 2 with ``depthloop: error: ...``."""
    args = build_parser().parse_args(_joined_values(sys.argv[1:] if argv is None else argv))
    run_stage(PROG, lambda: print(f"{PROG}: {args.run(args)}"))


if __name__ == "__main__":
    main()
