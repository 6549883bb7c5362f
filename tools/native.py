"""Time ``depthloop fill`` on a tree of native-size (2048x1024) frames, end to end through the
command: reading, filling and writing each frame, per frame and with its peak memory; the I/O
floor of any fill through the command; and the same tree filled on a local Dask cluster of 1
and 2 workers.

Frames are the embedded test split upscaled to the size (disparity scaled with the width,
nearest-neighbour, so the holes keep their shapes), or random frames without the pipeline's
data. Each method fills the tree in a fresh process that notes when each frame's result is
written: from the first to the last, over ``frames - 1``, is the time per frame without
start-up (imports, loading the filler, tracing its ONNX graph) and the first frame. Peak
memory is the process's maximum RSS.

The floor (``io_floor``) runs the same way through the command's pipelined reader and writer
(``depthloop.command.frame_jobs.write_jobs``) with a "fill" that does nothing: it reads the
left, right and disparity PNGs of each frame and writes the map back. Each method's
``<method>_native_floor_ratio`` is its time per frame over the floor's. Where a method reads
less, ``<method>_native_own_floor_ratio`` is over the floor that reads what it reads:
``io_floor_left_only`` (a tree without right views: the left view and the map) or
``io_floor_disparity_only`` (the map alone, as the classical fills read it).

The other formats (docs/formats.md) get a floor each, through the same reader and writer, on
the same frames written as a KITTI tree, Middlebury scenes with PFM maps and Middlebury scenes
with ``.npy`` maps: ``io_floor_<format>`` reads the views and the map and writes the map back
in its format, ``io_floor_<format>_disparity_only`` the map alone; each ``_format_ratio`` is
over the Cityscapes floor of the same kind, timed in the same rounds. ``measure`` times
``depthloop measure`` on the tree of pairs (the project's SGBM, then the default fill), and
``measure_pieces_ms`` its matcher and its fill on one pair in this process.

    python -m tools.native [--frames 8] [--rounds 3] [--size 2048 1024] [--skip-cluster]
        [--only-formats] [--out FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import cast

import cv2
import numpy as np

from depthloop.command.frame_jobs import tree_jobs, write_jobs
from depthloop.errors import run_stage
from depthloop.io.atomic import write_json
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
    encode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
    write_png,
)
from depthloop.io.formats import FORMATS, KITTI, NPY, PFM, MapFrame
from depthloop.io.guards import check_stage_outputs

NATIVE_SIZE = (2048, 1024)  # Cityscapes
NATIVE_FRAMES = 8
NATIVE_ROUNDS = 3  # fills of the tree per method, in turn; the median is reported
SOURCE_SPLIT = "test"
IO_FLOOR = "io_floor"  # the fill that does nothing, run by REPORTER as this argument
DISPARITY_ONLY = "--disparity-only"  # the floor's option: read the maps alone, as nearest does
MAPS_OPTION = "--maps"  # the floor's option: the maps folder or file of a KITTI / Middlebury tree
MEASURE = "measure"  # run ``depthloop measure`` on the tree of pairs, not ``fill``
# the other formats' trees: (layout, the map's format, its maps folder or file)
FORMAT_TREES = {
    "kitti": ("kitti", KITTI, "disp_occ_0"),
    "pfm": ("middlebury", PFM, "disp0.pfm"),
    "npy": ("middlebury", NPY, "disp0.npy"),
}
# the floor that reads what each method reads: all three PNGs, the left view and the map (a
# tree without right views), or the map alone (the classical fills need no RGB)
OWN_FLOORS = {
    "stereo_background": IO_FLOOR,
    "guided": IO_FLOOR,
    "guided_left_only": f"{IO_FLOOR}_left_only",
    "nearest": f"{IO_FLOOR}_disparity_only",
    "background": f"{IO_FLOOR}_disparity_only",
}


def source_frames(
    count: int, prepared: Path, gen0: Path, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``count`` (measured codes, RGB, right RGB) of the embedded test split, or random ones
    without it (the right view then the left one moved 8 px)."""
    index = prepared / "frames.csv"
    if index.is_file() and gen0.is_dir():
        frames = [f for f in read_frame_index(index) if f.split == SOURCE_SPLIT][:count]
        return [
            (
                read_disparity(frame_path(gen0, "disparity", frame)),
                read_rgb(frame_path(prepared, "leftImg8bit", frame)),
                read_rgb(frame_path(prepared, "rightImg8bit", frame)),
            )
            for frame in frames
        ]
    rng = np.random.default_rng(seed)
    randoms = []
    for _ in range(count):  # drawn in the order they always were: the same random frames
        codes = encode_disparity(rng.uniform(1, 64, (240, 480)), rng.random((240, 480)) > 0.5)
        rgb = rng.integers(0, 256, (240, 480, 3), dtype=np.uint8)
        randoms.append((codes, rgb, np.roll(rgb, -8, axis=1)))
    return randoms


def upscaled(codes: np.ndarray, rgb: np.ndarray, size: tuple[int, int]) -> tuple:
    """A frame at ``size`` (width, height): holes and disparities nearest-neighbour, the
    disparity scaled with the width, RGB bilinear."""
    disparity, valid = decode_disparity(codes)
    factor = np.float32(size[0] / codes.shape[1])
    near = cv2.INTER_NEAREST
    big = cv2.resize(disparity, size, interpolation=near) * factor
    measured = cv2.resize(valid.astype(np.uint8), size, interpolation=near) > 0
    return encode_disparity(big, measured), cv2.resize(rgb, size, interpolation=cv2.INTER_LINEAR)


def write_tree(
    root: Path, frames: list[tuple], size: tuple[int, int], right_views: bool = True
) -> None:
    """A Cityscapes tree of ``frames`` upscaled to ``size`` under ``root`` (``rightImg8bit/``
    too with ``right_views``)."""
    for number, (codes, rgb, right) in enumerate(frames):
        frame = Frame(SOURCE_SPLIT, "native", 0, number)
        big_codes, big_rgb = upscaled(codes, rgb, size)
        write_png(frame_path(root, "disparity", frame), big_codes)
        write_png(frame_path(root, "leftImg8bit", frame), big_rgb)
        if right_views:
            big_right = cv2.resize(right, size, interpolation=cv2.INTER_LINEAR)
            write_png(frame_path(root, "rightImg8bit", frame), big_right)


def write_format_tree(root: Path, frames: list[tuple], size: tuple[int, int], name: str) -> None:
    """The frames of ``write_tree`` upscaled to ``size`` as a tree of ``FORMAT_TREES[name]``:
    a KITTI tree (``image_2/``, ``image_3/``, the maps in KITTI's encoding) or one Middlebury
    scene folder per frame (``im0.png``, ``im1.png``, the map as PFM or ``.npy``)."""
    layout, map_format, maps = FORMAT_TREES[name]
    for number, (codes, rgb, right) in enumerate(frames):
        big_codes, big_rgb = upscaled(codes, rgb, size)
        big_right = cv2.resize(right, size, interpolation=cv2.INTER_LINEAR)
        stored = MapFrame.from_codes(map_format, big_codes, root).stored
        if layout == "kitti":
            files = {
                f"image_2/{number:06d}_10.png": big_rgb,
                f"image_3/{number:06d}_10.png": big_right,
            }
            map_path = root / maps / f"{number:06d}_10.png"
        else:
            scene = f"Scene{number:02d}"
            files = {f"{scene}/im0.png": big_rgb, f"{scene}/im1.png": big_right}
            map_path = root / scene / maps
        for relative, image in files.items():
            write_png(root / relative, image)
        map_path.parent.mkdir(parents=True, exist_ok=True)
        map_path.write_bytes(FORMATS[map_format].to_bytes(stored))


def copy_through_command_io(
    tree: Path, output: Path, rgb: bool = True, maps: str | None = None
) -> None:
    """Write each frame's disparity map of ``tree`` back under ``output`` through the command's
    pipelined reader and writer (``write_jobs``): the map read and, with ``rgb``, the left
    view and the right one where the tree has them; the map written unchanged in its format
    (``maps``: a KITTI tree's maps folder or a Middlebury scene's map file)."""
    from depthloop.command.frame_jobs import tree_has_right_views

    right = rgb and tree_has_right_views(tree)
    jobs = tree_jobs(tree, None, disparity=True, rgb=rgb, right=right, maps=maps)
    unchanged = lambda codes, *views: codes  # noqa: E731
    write_jobs(jobs, output, unchanged, IO_FLOOR, folder=True, replace=False)


# runs the command (or, given IO_FLOOR, copy_through_command_io), noting when each frame's
# result is written, then prints those times and the process's peak RSS (VmHWM, reset by exec,
# unlike getrusage's maxrss, which a child forked from a large parent inherits)
REPORTER = f"""
import sys, time
from pathlib import Path
import depthloop.command.frame_jobs as jobs
written, write = [], jobs.write_frame
def timed_write(*args):
    write(*args)
    written.append(time.perf_counter())
jobs.write_frame = timed_write
start = time.perf_counter()
try:
    if sys.argv[1] == "{IO_FLOOR}":
        from tools.native import copy_through_command_io
        rgb = "{DISPARITY_ONLY}" not in sys.argv
        flag = "{MAPS_OPTION}"
        maps = sys.argv[sys.argv.index(flag) + 1] if flag in sys.argv else None
        copy_through_command_io(Path(sys.argv[2]), Path(sys.argv[3]), rgb, maps)
    else:
        from depthloop.cli import main
        main(sys.argv[1:])
finally:
    with open("/proc/self/status") as status:
        peak = next(l for l in status if l.startswith("VmHWM:")).split()[1]
    times = " ".join(str(t - start) for t in written)
    sys.stderr.write(f"\\nREPORT {{peak}} {{times}}\\n")
"""


def run_fill(tree: Path, output: Path, options: list[str]) -> tuple[list[float], float]:
    """(seconds from the start of the command to each frame's result being written, peak RSS
    MB) of ``depthloop fill tree output *options`` in a fresh process; with ``options``
    ``[IO_FLOOR]`` (and ``DISPARITY_ONLY``), of ``copy_through_command_io(tree, output)``."""
    named = options[:1] in ([IO_FLOOR], [MEASURE])  # the floor's, measure's: not fill's options
    action = options[:1] if named else ["fill"]
    arguments = [str(tree), str(output), *(options[1:] if named else options)]
    command = [sys.executable, "-c", REPORTER, *action, *arguments]
    result = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(action)} {options} failed: {result.stderr[-2000:]}")
    peak_kib, *written = result.stderr.rsplit("REPORT ", 1)[1].split()
    return sorted(map(float, written)), int(peak_kib) / 1024


def native_rows(
    methods: dict[str, list[str]],
    frames: int = NATIVE_FRAMES,
    size: tuple[int, int] = NATIVE_SIZE,
    prepared: Path = Path("data/prepared"),
    gen0: Path = Path("data/gen_0"),
    right_views: bool = True,
    rounds: int = 1,
) -> dict[str, float]:
    """``<name>_native_s_per_frame`` (from the first frame written to the last, over
    ``frames - 1``; the median of ``rounds``, and its fastest as ``_min_s_per_frame``),
    ``<name>_native_startup_s`` (to the first frame written) and ``<name>_native_peak_rss_mb``
    for each method (name -> ``depthloop fill`` options, or ``[IO_FLOOR]`` for the floor) on a
    tree of ``frames`` frames at ``size`` (with ``right_views``, its ``rightImg8bit/`` too).
    The rounds go over all methods in turn, so load from other processes slows each alike."""
    if frames < 2:
        raise ValueError(f"native timing needs at least 2 frames, got {frames}")
    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name in methods}
    with tempfile.TemporaryDirectory(prefix="native-") as work:
        tree = Path(work) / "tree"
        write_tree(tree, source_frames(frames, prepared, gen0), size, right_views)
        for number in range(rounds):
            for name, options in methods.items():
                output = Path(work) / f"out_{name}_{number}"
                written, peak = run_fill(tree, output, options)
                shutil.rmtree(output)
                runs[name].append(((written[-1] - written[0]) / (frames - 1), written[0], peak))
    return native_summary(runs)


def cluster_rows(
    options: list[str],
    frames: int = NATIVE_FRAMES,
    size: tuple[int, int] = NATIVE_SIZE,
    prepared: Path = Path("data/prepared"),
    gen0: Path = Path("data/gen_0"),
) -> dict[str, float]:
    """Wall time of filling the ``frames`` tree on a local Dask cluster of 1 and of 2 worker
    processes (one thread each), the cluster's own start-up measured apart."""
    from distributed import LocalCluster

    report: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="cluster-") as work:
        tree = Path(work) / "tree"
        write_tree(tree, source_frames(frames, prepared, gen0), size)
        for workers in (1, 2):
            start = time.perf_counter()
            with LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                report[f"cluster_{workers}_startup_s"] = time.perf_counter() - start
                output = Path(work) / f"out_{workers}"
                start = time.perf_counter()  # the whole command: the workers write the frames
                run_fill(tree, output, [*options, "--cluster", cluster.scheduler_address])
                report[f"cluster_{workers}_fill_s"] = time.perf_counter() - start
    return report


def guided_pieces(
    checkpoint: Path,
    size: tuple[int, int] = NATIVE_SIZE,
    runs: int = 3,
    prepared: Path = Path("data/prepared"),
    gen0: Path = Path("data/gen_0"),
) -> dict[str, float]:
    """Milliseconds (median of ``runs``) of each piece of the guided fill of one frame at
    ``size``, in this process, as ``depthloop fill`` runs them."""
    import torch

    from depthloop.fill.candidates import candidate_fills, nearest_measurement
    from depthloop.fill.filler import encode_confidence
    from depthloop.fill.runtime import NetworkRunner
    from depthloop.learned.guided import (
        NETWORK_MAX_WIDTH,
        at_holes,
        fixed_at_holes,
        hole_pixels,
        mixture_at_holes,
        network_input,
        network_stride,
        residual_fraction_of,
        upsampled_at_holes,
    )
    from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint

    codes, rgb = upscaled(*source_frames(1, prepared, gen0)[0][:2], size)
    loaded = load_checkpoint(checkpoint, GUIDED_KIND)
    network = NetworkRunner(loaded.model, torch.device("cpu"))
    disparity, valid = decode_disparity(codes)
    stride = network_stride(size[0], NETWORK_MAX_WIDTH)
    x, candidates, scale = network_input(disparity, valid, rgb, stride)
    coarse = network(x)
    holes = hole_pixels(codes)
    hole_candidates = at_holes(candidates, holes)
    raw = upsampled_at_holes(coarse, holes, *codes.shape)
    fraction = residual_fraction_of(loaded)
    fixed = fixed_at_holes(disparity, valid, holes, hole_candidates)
    filled, confidence = mixture_at_holes(
        codes, holes, hole_candidates, raw, scale, fraction, fixed
    )

    def write_pair(work: Path) -> None:
        write_png(work / "d.png", filled)
        write_png(work / "c.png", encode_confidence(confidence))

    with tempfile.TemporaryDirectory(prefix="pieces-") as work:
        # the pieces of ``guided_prepare`` (without the band match) and ``guided_finish``
        pieces = {
            "decode": lambda: decode_disparity(codes),
            "nearest_measurement": lambda: nearest_measurement(disparity, valid),
            "candidate_fills": lambda: candidate_fills(disparity, valid),
            "network_input_total": lambda: network_input(disparity, valid, rgb, stride),
            "candidates_at_holes": lambda: at_holes(candidates, hole_pixels(codes)),
            "fixed_at_holes": lambda: fixed_at_holes(disparity, valid, holes, hole_candidates),
            f"network_1/{stride}": lambda: network(x),
            "upsample_at_holes": lambda: upsampled_at_holes(coarse, holes, *codes.shape),
            "mixture_at_holes": lambda: mixture_at_holes(
                codes, holes, hole_candidates, raw, scale, fraction, fixed
            ),
            "write_png_pair": lambda: write_pair(Path(work)),
        }
        return piece_times(pieces, runs, warm_up=True)


def format_rows(
    frames: int = NATIVE_FRAMES,
    size: tuple[int, int] = NATIVE_SIZE,
    rounds: int = 1,
    prepared: Path = Path("data/prepared"),
    gen0: Path = Path("data/gen_0"),
) -> dict[str, object]:
    """The I/O floor of each format against the Cityscapes one, and ``depthloop measure`` on
    the tree of pairs: for each of the Cityscapes tree and the ``FORMAT_TREES`` (the same
    frames at ``size``), ``io_floor_<format>`` (the views and the map read, the map written in
    its format) and ``io_floor_<format>_disparity_only`` (the map alone), each
    ``_native_s_per_frame`` as ``native_rows`` times it and ``_format_ratio`` over the
    Cityscapes floor of the same kind; ``measure_native_*`` likewise. The rounds go over every
    row in turn."""
    if frames < 2:
        raise ValueError(f"native timing needs at least 2 frames, got {frames}")
    runs: dict[str, list[tuple[float, float, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="formats-") as work:
        source = source_frames(frames, prepared, gen0)
        trees: dict[str, tuple[Path, list[str]]] = {"cityscapes": (Path(work) / "cityscapes", [])}
        write_tree(trees["cityscapes"][0], source, size)
        for name, (_, _, maps_name) in FORMAT_TREES.items():
            trees[name] = (Path(work) / name, [MAPS_OPTION, maps_name])
            write_format_tree(trees[name][0], source, size, name)
        rows = {}
        for name, (tree, maps) in trees.items():
            rows[f"{IO_FLOOR}_{name}"] = (tree, [IO_FLOOR, *maps])
            rows[f"{IO_FLOOR}_{name}_disparity_only"] = (tree, [IO_FLOOR, DISPARITY_ONLY, *maps])
        search = ["--max-disparity", str(measure_range(size[0]))]
        rows[MEASURE] = (trees["cityscapes"][0], [MEASURE, *search])
        for number in range(rounds):
            for row, (tree, options) in rows.items():
                output = Path(work) / f"out_{row}_{number}"
                written, peak = run_fill(tree, output, options)
                shutil.rmtree(output)
                seconds = (written[-1] - written[0]) / (frames - 1)
                runs.setdefault(row, []).append((seconds, written[0], peak))
    report: dict[str, object] = dict(native_summary(runs))
    times = {key: cast(float, value) for key, value in report.items()}
    for name in FORMAT_TREES:
        for kind in ("", "_disparity_only"):
            seconds = times[f"{IO_FLOOR}_{name}{kind}_native_s_per_frame"]
            floor = times[f"{IO_FLOOR}_cityscapes{kind}_native_s_per_frame"]
            report[f"{IO_FLOOR}_{name}{kind}_format_ratio"] = seconds / floor
    report["measure_pieces_ms"] = measure_pieces(size, prepared=prepared, gen0=gen0)
    return report


def piece_times(
    pieces: dict[str, Callable[[], object]], runs: int, warm_up: bool = False
) -> dict[str, float]:
    """Milliseconds, the median of ``runs`` calls, of each piece (after one untimed call
    with ``warm_up``)."""
    times = {}
    for name, piece in pieces.items():
        if warm_up:
            piece()
        samples = []
        for _ in range(runs):
            start = time.perf_counter()
            piece()
            samples.append((time.perf_counter() - start) * 1000)
        times[name] = statistics.median(samples)
    return times


def native_summary(runs: dict[str, list[tuple[float, float, float]]]) -> dict[str, float]:
    """Per row: the median and fastest seconds per frame, the median start-up and the peak
    memory of its rounds ((s per frame, start-up s, peak MB) each)."""
    report: dict[str, float] = {}
    for name, samples in runs.items():
        per_frame, startups, peaks = zip(*samples, strict=True)
        report[f"{name}_native_s_per_frame"] = statistics.median(per_frame)
        report[f"{name}_native_min_s_per_frame"] = min(per_frame)
        report[f"{name}_native_startup_s"] = statistics.median(startups)
        report[f"{name}_native_peak_rss_mb"] = max(peaks)
    return report


def measure_range(width: int) -> int:
    """``depthloop measure``'s search range at ``width``: its default (a driving scene's at
    Cityscapes' size), or on a tiny frame the multiple of 16 that SGBM still fits in."""
    from depthloop.command.measure import DEFAULT_MAX_DISPARITY, SEARCH_STEP

    fits = max(SEARCH_STEP, width // 4 // SEARCH_STEP * SEARCH_STEP)
    return min(DEFAULT_MAX_DISPARITY, fits)


def measure_pieces(
    size: tuple[int, int] = NATIVE_SIZE,
    runs: int = 3,
    prepared: Path = Path("data/prepared"),
    gen0: Path = Path("data/gen_0"),
) -> dict[str, float]:
    """Milliseconds (median of ``runs``) of the pieces of ``depthloop measure`` on one pair at
    ``size``, in this process: the project's SGBM, and the default fill of its map."""
    from depthloop.command.measure import BLOCK_SIZE
    from depthloop.fill.filler import classical_filler
    from depthloop.stereo.matcher import measure_disparity

    codes, rgb, right = source_frames(1, prepared, gen0)[0]
    left = upscaled(codes, rgb, size)[1]
    right = cv2.resize(right, size, interpolation=cv2.INTER_LINEAR)
    search = measure_range(size[0])
    measured = encode_disparity(*measure_disparity(left, right, search, BLOCK_SIZE))
    filler = classical_filler("stereo_background")
    pieces = {
        "sgbm": lambda: measure_disparity(left, right, search, BLOCK_SIZE),
        "default_fill": lambda: filler.fill(measured, left, right),
    }
    return piece_times(pieces, runs)


def floor_ratios(report: Mapping[str, object]) -> dict[str, float]:
    """``<method>_native_floor_ratio``: each method's time per frame over the I/O floor's
    (which reads all three PNGs); ``<method>_native_own_floor_ratio``: over the floor that
    reads what the method reads (``OWN_FLOORS``), where the report has it."""
    suffix = "_native_s_per_frame"
    times = {key: cast(float, value) for key, value in report.items() if key.endswith(suffix)}
    floor = times[IO_FLOOR + suffix]
    ratios = {}
    for key, seconds in times.items():
        method = key.removesuffix(suffix)
        if not key.startswith(IO_FLOOR):
            ratios[f"{method}_native_floor_ratio"] = seconds / floor
            own = OWN_FLOORS.get(method, "") + suffix
            if own in times:
                ratios[f"{method}_native_own_floor_ratio"] = seconds / times[own]
    return ratios


def native_report(
    frames: int = NATIVE_FRAMES,
    size: tuple[int, int] = NATIVE_SIZE,
    cluster: bool = True,
    rounds: int = NATIVE_ROUNDS,
    only_formats: bool = False,
) -> dict:
    """The I/O floor, the default, the guided filler and the classical fills through
    ``depthloop fill`` on a tree of ``frames`` frames at ``size`` (medians of ``rounds``),
    each with its ratio to the floor; the guided filler's pieces; and the guided fill on a
    local Dask cluster of 1 and 2 workers when Dask is installed; the other formats' floors
    and ``measure`` (``format_rows``), alone with ``only_formats``. The guided filler is the
    pipeline's checkpoint when it exists, else random weights (speed does not depend on
    them)."""
    report = {"native_size": f"{size[0]}x{size[1]}", "native_frames": frames}
    report |= {"native_rounds": rounds}
    report |= format_rows(frames, size, rounds)
    if only_formats:
        return report
    # imported here: the floor's process imports this module and needs neither (nor torch)
    from depthloop.command.fill import default_checkpoint
    from tools.bench_networks import save_random_guided

    with tempfile.TemporaryDirectory(prefix="native-model-") as work:
        checkpoint, _ = default_checkpoint("guided")
        if not checkpoint.is_file():
            checkpoint = save_random_guided(Path(work) / "guided.pt")
        guided = ["--method", "guided", "--model", str(checkpoint)]
        # the tree with right views: the floor, the default, and the guided filler matching
        # the band again
        stereo = {IO_FLOOR: [IO_FLOOR], "stereo_background": ["--method", "stereo_background"]}
        stereo["guided"] = guided
        # the same frames without: the floor without the right read (and reading the maps
        # alone), the guided filler on the left view alone, the plain fills
        left_only = {f"{IO_FLOOR}_left_only": [IO_FLOOR], "guided_left_only": guided}
        left_only[f"{IO_FLOOR}_disparity_only"] = [IO_FLOOR, DISPARITY_ONLY]
        left_only["nearest"] = ["--method", "nearest"]
        left_only["background"] = ["--method", "background"]  # the default without right views
        report |= {"native_guided_checkpoint": str(checkpoint)}
        report |= native_rows(stereo, frames, size, rounds=rounds)
        report |= native_rows(left_only, frames, size, right_views=False, rounds=rounds)
        report |= floor_ratios(report)
        report["guided_native_pieces_ms"] = guided_pieces(checkpoint, size)
        if cluster and importlib.util.find_spec("distributed") is not None:
            report |= cluster_rows(guided, frames, size)
    return report


def format_native(report: dict) -> str:
    """The per-frame table of the methods through the command, the floor first."""
    suffix = "_native_s_per_frame"
    names = [key.removesuffix(suffix) for key in report if key.endswith(suffix)]
    lines = [
        f"{'method':<24} {'s/frame (min)':>14} {'x floor':>8} {'x own':>6} {'start-up s':>10} "
        f"{'peak MB':>8}"
    ]
    for name in names:
        ratio = report.get(f"{name}_native_floor_ratio", report.get(f"{name}_format_ratio"))
        own = report.get(f"{name}_native_own_floor_ratio")
        per_frame = f"{report[name + suffix]:.3f} ({report[f'{name}_native_min_s_per_frame']:.3f})"
        lines.append(
            f"{name:<24} {per_frame:>14} "
            f"{'-' if ratio is None else f'{ratio:.2f}':>8} "
            f"{'-' if own is None else f'{own:.2f}':>6} "
            f"{report[f'{name}_native_startup_s']:>10.1f} "
            f"{report[f'{name}_native_peak_rss_mb']:>8.0f}"
        )
    shown = {f"{name}{end}" for name in names for end in (suffix, "_native_startup_s")}
    shown |= {
        f"{name}_native_{end}" for name in names for end in ("peak_rss_mb", "min_s_per_frame")
    }
    shown |= {
        f"{name}_native_{end}" for name in names for end in ("floor_ratio", "own_floor_ratio")
    }
    shown |= {f"{name}_format_ratio" for name in names}
    lines += [f"{key}: {value}" for key, value in report.items() if key not in shown]
    return "\n".join(lines)


def main() -> None:
    from tools.bench_common import add_size_argument, load_average

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--frames", type=int, default=NATIVE_FRAMES, help="frames of the tree")
    parser.add_argument(
        "--skip-cluster", action="store_true", help="skip the local Dask cluster rows"
    )
    parser.add_argument(
        "--rounds", type=int, default=NATIVE_ROUNDS, help="fills of the tree per method"
    )
    parser.add_argument(
        "--only-formats",
        action="store_true",
        help="only the other formats' floors and depthloop measure (format_rows)",
    )
    add_size_argument(parser, NATIVE_SIZE)
    args = parser.parse_args()
    if args.out is not None:  # refused now, not after the timing
        check_stage_outputs([], files=[(args.out, ".json")])
    start = load_average()
    print(f"{args.size[0]}x{args.size[1]}, {args.frames} frames, at start {start}")
    report = native_report(
        args.frames, tuple(args.size), not args.skip_cluster, args.rounds, args.only_formats
    )
    print(format_native(report))
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"start": start, "end": load_average()} | report)


if __name__ == "__main__":
    run_stage("bench", main)
