"""What the PNG writer's settings cost on filled 2048x1024 disparity maps (uint16): write time
(encoding and the file write), decode time and file size for each zlib compression level
(``cv2.IMWRITE_PNG_COMPRESSION`` 0-9), each zlib strategy (``cv2.IMWRITE_PNG_STRATEGY``) and
each PNG row filter (``cv2.IMWRITE_PNG_FILTER``), against OpenCV's default, which
``depthloop.io.cityscapes.write_png`` writes.

The maps are what ``depthloop fill`` writes: synthetic street scenes rendered at the size with
the embedded dataset's camera scaled to it (``params.yaml``, ``synthesize``), measured by the
project's SGBM and filled by the default (``stereo_background``). Every setting's file is
checked to be a 16-bit greyscale PNG that OpenCV (the project's reader) and Pillow decode to
the same codes. Times are medians of round-robin runs (``tools.bench_common.measure``).

    python -m tools.png_levels [--frames 2] [--size 2048 1024] [--runs 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import math
import struct
import tempfile
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from depthloop.data.synthetic.render import render_stereo_frame
from depthloop.data.synthetic.shading import ego_vehicle_mask
from depthloop.errors import run_stage
from depthloop.fill.filler import classical_filler
from depthloop.io.atomic import write_json
from depthloop.io.cityscapes import Camera, encode_disparity, read_disparity
from depthloop.io.guards import check_stage_outputs
from depthloop.params import load_params
from depthloop.stereo.matcher import measure_disparity
from tools.bench_common import Row, add_size_argument, load_average, measure

SIZE = (2048, 1024)  # Cityscapes
FRAMES = 2  # rendering one takes ~10 s at 2048x1024; two show how much sizes vary
RUNS = 5  # level 9 takes ~2 s a frame: a few runs, after measure's warm-up
SGBM_RANGE_STEP = 16  # StereoSGBM's search range is a multiple of 16
DEFAULT = "OpenCV default (level 1, sub filter, RLE)"
C, S, F = cv2.IMWRITE_PNG_COMPRESSION, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_FILTER
STRATEGIES = {
    "default": cv2.IMWRITE_PNG_STRATEGY_DEFAULT,
    "filtered": cv2.IMWRITE_PNG_STRATEGY_FILTERED,
    "huffman only": cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
    "RLE": cv2.IMWRITE_PNG_STRATEGY_RLE,
    "fixed": cv2.IMWRITE_PNG_STRATEGY_FIXED,
}
FILTERS = {
    "none": cv2.IMWRITE_PNG_FILTER_NONE,
    "up": cv2.IMWRITE_PNG_FILTER_UP,
    "avg": cv2.IMWRITE_PNG_FILTER_AVG,
    "paeth": cv2.IMWRITE_PNG_FILTER_PAETH,
    "fast filters": cv2.IMWRITE_PNG_FAST_FILTERS,
}
# setting -> cv2.imencode params. OpenCV's default is level 1 with the sub filter and the RLE
# strategy; giving a level alone switches to the default strategy and libpng's adaptive filters.
SETTINGS: dict[str, list[int]] = {
    DEFAULT: [],
    **{f"level {level}": [C, level] for level in range(10)},
    **{
        f"level 1, sub filter, strategy {name}": [C, 1, F, cv2.IMWRITE_PNG_FILTER_SUB, S, value]
        for name, value in STRATEGIES.items()
    },
    **{
        f"level 1, RLE, filter {name}": [C, 1, S, cv2.IMWRITE_PNG_STRATEGY_RLE, F, value]
        for name, value in FILTERS.items()
    },
    "level 0 (stored), filter none": [C, 0, F, cv2.IMWRITE_PNG_FILTER_NONE],
}
PNG_IHDR = struct.Struct(">8xI4sIIBB")  # after the signature: length, IHDR, size, depth, colour
GREYSCALE = 0  # PNG colour type


def filled_maps(count: int, size: tuple[int, int]) -> list[np.ndarray]:
    """``count`` filled disparity maps (uint16 codes) at ``size``: scenes rendered with the
    embedded dataset's camera scaled to the width, measured by SGBM, filled by the default."""
    synth = load_params().synthesize
    width, height = size
    scale = width / synth.width
    camera = Camera(
        synth.baseline_m, synth.fx_px * scale, synth.fx_px * scale, width / 2, height / 2
    )
    search = SGBM_RANGE_STEP * math.ceil(synth.max_disparity * scale / SGBM_RANGE_STEP)
    fill = classical_filler("stereo_background")
    maps = []
    for seed in range(count):
        stereo = render_stereo_frame(seed, width, height, camera)
        disparity, valid = measure_disparity(stereo.left, stereo.right, search, synth.block_size)
        valid = valid & ~ego_vehicle_mask(width, height)  # as the embedded dataset masks it
        codes = encode_disparity(disparity, valid)
        maps.append(fill.fill(codes, stereo.left, stereo.right).disparity)
    return maps


def encoded(codes: np.ndarray, params: list[int]) -> bytes:
    ok, buffer = cv2.imencode(".png", codes, params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode with {params}")
    return buffer.tobytes()


def write(path: Path, codes: np.ndarray, params: list[int]) -> None:
    """Encode and write, as ``write_png`` does."""
    with open(path, "wb") as file:
        file.write(encoded(codes, params))


def check_decodes(path: Path, codes: np.ndarray) -> None:
    """``path`` is a 16-bit greyscale PNG that OpenCV and Pillow decode to ``codes``."""
    _, kind, width, height, depth, colour = PNG_IHDR.unpack(path.read_bytes()[: PNG_IHDR.size])
    if (kind, width, height, depth, colour) != (b"IHDR", *codes.shape[::-1], 16, GREYSCALE):
        raise AssertionError(f"{path}: {width}x{height} depth {depth} colour type {colour}")
    with Image.open(path) as image:
        pillow = np.asarray(image)
    for reader, decoded in (("OpenCV", read_disparity(path)), ("Pillow", pillow)):
        if decoded.dtype != np.uint16 or not np.array_equal(decoded, codes):
            raise AssertionError(f"{path}: {reader} decodes other codes ({decoded.dtype})")


def png_levels(frames: int = FRAMES, size: tuple[int, int] = SIZE, runs: int = RUNS) -> list[dict]:
    """Per setting: median (and fastest) write and decode ms per frame, mean file size, and
    both against OpenCV's default; every file checked by ``check_decodes``."""
    maps = filled_maps(frames, size)
    with tempfile.TemporaryDirectory(prefix="png-levels-") as work:
        writes, decodes, sizes, same = [], [], {}, {}
        default_bytes = encoded(maps[0], SETTINGS[DEFAULT])
        for number, (name, params) in enumerate(SETTINGS.items()):
            paths = [Path(work) / f"{number}_{index}.png" for index in range(frames)]
            for path, codes in zip(paths, maps, strict=True):
                write(path, codes, params)
                check_decodes(path, codes)
            sizes[name] = float(np.mean([path.stat().st_size for path in paths]))
            same[name] = paths[0].read_bytes() == default_bytes

            def write_all(paths=paths, params=params) -> None:
                for path, codes in zip(paths, maps, strict=True):
                    write(path, codes, params)

            def decode_all(paths=paths) -> None:
                for path in paths:
                    read_disparity(path)

            writes.append(Row(name, "opencv", {frames: write_all}))
            decodes.append(Row(name, "opencv", {frames: decode_all}))
        measure(writes + decodes, runs)
    base_ms, base_bytes = writes[0].ms_per_frame[frames], sizes[DEFAULT]
    return [
        {
            "setting": name,
            "params": params,
            "write_ms": row.ms_per_frame[frames],
            "write_min_ms": row.min_ms_per_frame[frames],
            "decode_ms": decode.ms_per_frame[frames],
            "size_mb": sizes[name] / 1e6,
            "write_vs_default": row.ms_per_frame[frames] / base_ms,
            "size_vs_default": sizes[name] / base_bytes,
            "same_bytes_as_default": same[name],
        }
        for (name, params), row, decode in zip(SETTINGS.items(), writes, decodes, strict=True)
    ]


def format_levels(results: list[dict]) -> str:
    lines = [
        f"{'setting':<44} {'write ms (min)':>16} {'decode ms':>10} {'MB':>7} "
        f"{'write x':>8} {'size x':>7} same bytes"
    ]
    for r in results:
        write_ms = f"{r['write_ms']:.1f} ({r['write_min_ms']:.1f})"
        lines.append(
            f"{r['setting']:<44} {write_ms:>16} {r['decode_ms']:>10.1f} {r['size_mb']:>7.3f} "
            f"{r['write_vs_default']:>8.2f} {r['size_vs_default']:>7.2f} "
            f"{'yes' if r['same_bytes_as_default'] else ''}"
        )
    return "\n".join(lines)


def png_report(frames: int = FRAMES, size: tuple[int, int] = SIZE, runs: int = RUNS) -> dict:
    """The settings measured and printed, as bench.json's ``png_levels*`` keys."""
    results = png_levels(frames, size, runs)
    print(format_levels(results))
    return {"png_levels_size": f"{size[0]}x{size[1]}", "png_levels_frames": frames} | {
        "png_levels_runs": runs,
        "png_levels": results,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--frames", type=int, default=FRAMES, help="filled maps to write")
    parser.add_argument("--runs", type=int, default=RUNS, help="timed runs per setting")
    add_size_argument(parser, SIZE)
    args = parser.parse_args()
    if args.out is not None:  # refused now, not after the timing
        check_stage_outputs([], files=[(args.out, ".json")])
    start = load_average()
    print(f"{args.size[0]}x{args.size[1]}, {args.frames} filled maps, at start {start}")
    report = png_report(args.frames, tuple(args.size), args.runs)
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"start": start, "end": load_average()} | report)


if __name__ == "__main__":
    run_stage("bench", main)
