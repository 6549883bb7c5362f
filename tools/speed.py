"""Time hole filling on CPU at 480x320: the paper's per-pixel loop, the vectorised fill, the
nearest fill, predict+fill, the completion network and the guided filler, in torch eager and
ONNX Runtime, in one run. ``--out`` writes the rows and the batch-1 summary (``guided_ms``,
``completion_ms``, ``predict_fill_ms``, ``nearest_ms``; ONNX Runtime for the networks).

It then fills a tree of 2048x1024 frames through ``depthloop fill`` (``tools.native``), per
frame without start-up and with peak memory (``<method>_native_s_per_frame``,
``<method>_native_peak_rss_mb``): with right views the default (``stereo_background``) and the
guided filler, which then match the band again; without them the guided filler
(``guided_left_only``) and the nearest and background fills; and the guided fill on a local
Dask cluster of 1 and 2 workers (``cluster_*``).

Weights are random: the time of a forward pass does not depend on them. ``--tradeoff`` times a
list of completion designs and, given the pipeline's data, trains and scores each one.

    python -m tools.speed [--out metrics/bench.json]
    python -m tools.speed --tradeoff [--prepared data/prepared --gen0 data/gen_0
        --target data/gen_5 --loop-model models/unet_5.pt --train-epochs 3]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import importlib.util
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from depthloop.classical import fill_nearest
from depthloop.cli import default_checkpoint
from depthloop.errors import DepthloopError, run_stage
from depthloop.evaluation.timing import WARMUP_RUNS
from depthloop.fill.guided import guided_result, network_input, residual_fraction_of
from depthloop.fill.holes import fill_holes
from depthloop.fill.inference import run_network
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.io.outputs import check_stage_outputs, write_json
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    GUIDED_KIND,
    LOOP_KIND,
    LoadedModel,
    save_checkpoint,
)
from depthloop.network.encodings import completion_input, input_channels, rgb_input
from depthloop.network.export import export_onnx, ort_session, run_onnx, run_onnx_raw
from depthloop.network.guided_encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.network.unet import UNet
from depthloop.params import load_params
from depthloop.pipeline.completion import (
    completion_config,
    score_completion,
    train_completion_unet,
)
from tools.native import NATIVE_FRAMES, NATIVE_SIZE, cluster_rows, guided_pieces, native_rows

WIDTH, HEIGHT = 480, 320  # the paper's model resolution
TORCH_THREADS = 2  # the 2-core budget the speed targets are set for
ORT_THREADS = 2
RUNS = 20  # timed calls per row; the median is reported
BATCHES = (1, 8)
HOLE_FRACTION = 0.575  # Cityscapes' mean share of invalid pixels (SPEC, Appendix A)
SEED = 0
COMPLETION_TARGET_MS = 19.0  # the paper's completion time per frame, also the guided filler's
NEAREST_ROW = "fill: nearest (classical)"
GUIDED_ROW = "guided filler"
PREDICT_FILL_TARGET_MS = 50.0
ACCURACY_BUDGET = 0.5  # accuracy points a faster design may lose against the base-16 U-Net
PAPER_LOOP = {"in_channels": 3, "base_width": 16, "depth": 4, "separable": False}
SCORED_KEYS = ("accuracy", "measured_accuracy", "hole_mae_px")  # hole_mae_px: synthetic data only
# (base_width, depth, separable); the first is the reference the accuracy loss is measured from
TRADEOFF_DESIGNS = [
    (16, 4, False),
    (16, 4, True),
    (16, 3, False),
    (16, 3, True),
    (12, 4, False),
    (12, 4, True),
    (12, 3, False),
    (12, 3, True),
    (8, 4, False),
    (8, 4, True),
    (8, 3, False),
    (8, 3, True),
]


def fill_loop(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Algorithm 1 as the paper writes it: visit every pixel, take the prediction at holes.

    The reference the vectorised ``depthloop.fill.holes.fill_holes`` is timed against; nothing
    else uses it.
    """
    height, width = measured.shape
    filled = measured.copy()
    for y in range(height):
        for x in range(width):
            if measured[y, x] == 0:
                filled[y, x] = predicted[y, x]
    return filled


def random_frames(
    count: int, seed: int = SEED, size: tuple[int, int] = (WIDTH, HEIGHT)
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` (measured codes with holes, RGB) pairs at ``size`` (width, height)."""
    rng = np.random.default_rng(seed)
    width, height = size
    frames = []
    for _ in range(count):
        disparity = rng.uniform(1.0, 64.0, (height, width))
        holes = rng.random((height, width)) < HOLE_FRACTION
        rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        frames.append((encode_disparity(disparity, ~holes), rgb))
    return frames


def random_model(
    kind: str,
    model_args: dict,
    seed: int = SEED,
    extra: dict | None = None,
    size: tuple[int, int] = (WIDTH, HEIGHT),
) -> LoadedModel:
    """A random-weight network wrapped as a checkpoint at ``size`` (width, height) would load."""
    torch.manual_seed(seed)
    return LoadedModel(
        model=UNet(**model_args).eval(),
        kind=kind,
        model_args=dict(model_args),
        # the pipeline's scale; with random weights it only scales the outputs
        target_scale=load_params().train.target_scale,
        input_size=size,
        params={},
        extra=extra or {},
    )


def parameter_count(loaded: LoadedModel) -> int:
    return sum(p.numel() for p in loaded.model.parameters())


def network_batch(loaded: LoadedModel, frames: list) -> np.ndarray:
    """The (N, C, H, W) input of the frames: RGB for the loop model, codes + mask otherwise."""
    if loaded.kind == LOOP_KIND:
        return np.stack([rgb_input(rgb) for _, rgb in frames])
    return np.stack([completion_input(measured, loaded.target_scale) for measured, _ in frames])


def eager_contiguous(loaded: LoadedModel, batch: np.ndarray) -> np.ndarray:
    """Eager forward in the default (NCHW contiguous) layout, in disparity pixels."""
    with torch.inference_mode():
        out = loaded.model(torch.from_numpy(batch))
    return out[:, 0].numpy() * np.float32(loaded.target_scale)


def raw_network(
    loaded: LoadedModel, backend: str, session: ort.InferenceSession | None
) -> Callable[[np.ndarray], np.ndarray]:
    """``fn(batch) -> raw network output (N, C, H, W)`` on ``backend``."""
    if backend == "onnxruntime":
        return lambda batch: run_onnx_raw(session, batch)
    memory_format = torch.channels_last if "channels_last" in backend else torch.contiguous_format

    def forward(batch: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            x = torch.from_numpy(batch).contiguous(memory_format=memory_format)
            return loaded.model(x).numpy()

    return forward


def guided_filler(loaded: LoadedModel, backend: str, session: ort.InferenceSession | None):
    """``fn(frames) -> filled codes`` of the guided filler: its input (the candidate fills,
    distance transform) built per frame, one network call, the mixture and residual applied."""
    network = raw_network(loaded, backend, session)
    residual_fraction = residual_fraction_of(loaded)

    def fill_frames(frames: list) -> list[np.ndarray]:
        inputs = [network_input(*decode_disparity(measured), rgb, 1) for measured, rgb in frames]
        raw = network(np.stack([x for x, _, _ in inputs]))
        return [
            guided_result(measured, candidates, out, scale, residual_fraction)[0]
            for (measured, _), (_, candidates, scale), out in zip(frames, inputs, raw, strict=True)
        ]

    return fill_frames


def nearest_fill(frames: list) -> list[np.ndarray]:
    """The nearest-neighbour baseline on codes, per frame."""
    return [encode_disparity(fill_nearest(*decode_disparity(measured))) for measured, _ in frames]


def filler(loaded: LoadedModel, backend: str, session: ort.InferenceSession | None) -> Callable:
    """``fn(frames) -> filled codes``: build the input, run the network, Algorithm 1 per frame."""
    if loaded.kind == GUIDED_KIND:
        return guided_filler(loaded, backend, session)
    cpu = torch.device("cpu")
    if backend == "eager channels_last":
        network = lambda batch: run_network(loaded, torch.from_numpy(batch), cpu)  # noqa: E731
    elif backend == "eager contiguous":
        network = lambda batch: eager_contiguous(loaded, batch)  # noqa: E731
    else:
        network = lambda batch: run_onnx(session, batch, loaded.target_scale)  # noqa: E731

    def fill_frames(frames: list) -> list[np.ndarray]:
        predicted = network(network_batch(loaded, frames))
        return [
            fill_holes(measured, encode_disparity(disparity))
            for (measured, _), disparity in zip(frames, predicted, strict=True)
        ]

    return fill_frames


@dataclass
class Row:
    """One table row: batch size -> a call that processes that many frames."""

    method: str
    backend: str
    calls: dict[int, Callable[[], object]]
    target_ms: float | None = None
    params: int | None = None
    ms_per_frame: dict[int, float] = field(default_factory=dict)  # median, set by ``measure``
    min_ms_per_frame: dict[int, float] = field(default_factory=dict)  # fastest run

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "backend": self.backend,
            "params": self.params,
            "ms_per_frame": {f"batch_{b}": ms for b, ms in self.ms_per_frame.items()},
            "min_ms_per_frame": {f"batch_{b}": ms for b, ms in self.min_ms_per_frame.items()},
            "target_ms": self.target_ms,
        }


def measure(rows: list[Row], runs: int) -> None:
    """Set each row's median (and fastest) ms per frame over ``runs`` calls per batch size,
    after warm-up.

    The calls go round-robin over all rows, so load from other processes on shared cores
    slows every row alike instead of whichever row happened to run at the time; the fastest
    run is what the row costs when it had the cores to itself.
    """
    cases = [(row, batch, call) for row in rows for batch, call in row.calls.items()]
    for _, _, call in cases:
        for _ in range(WARMUP_RUNS):
            call()
    times: list[list[float]] = [[] for _ in cases]
    for _ in range(runs):
        for case_times, (_, _, call) in zip(times, cases, strict=True):
            start = time.perf_counter()
            call()
            case_times.append((time.perf_counter() - start) * 1000.0)
    for case_times, (row, batch, _) in zip(times, cases, strict=True):
        row.ms_per_frame[batch] = statistics.median(case_times) / batch
        row.min_ms_per_frame[batch] = min(case_times) / batch


def layout_copy(loaded: LoadedModel, memory_format: torch.memory_format) -> LoadedModel:
    """A copy of ``loaded`` whose weights are in ``memory_format``."""
    model = copy.deepcopy(loaded.model).to(memory_format=memory_format)
    return dataclasses.replace(loaded, model=model)


def network_rows(
    name: str,
    loaded: LoadedModel,
    frames: list,
    workdir: Path,
    backends: tuple[str, ...],
    batches: tuple[int, ...],
    target_ms: float | None,
) -> list[Row]:
    """One row per backend for a network: build input, forward, fill, per frame."""
    rows = []
    for backend in backends:
        if backend == "onnxruntime":
            path = workdir / f"{name.replace(' ', '_')}_{len(os.listdir(workdir))}.onnx"
            export_onnx(loaded, path, *loaded.input_size)
            session = ort_session(path, ORT_THREADS)
            model = loaded
        else:
            layout = torch.channels_last if "channels_last" in backend else torch.contiguous_format
            model, session = layout_copy(loaded, layout), None
        fn = filler(model, backend, session)
        calls = {batch: functools.partial(fn, frames[:batch]) for batch in batches}
        rows.append(Row(name, backend, calls, target_ms, parameter_count(loaded)))
    return rows


def designs_from_params() -> tuple[dict, dict]:
    """model_args of the pipeline's loop and completion networks, from params.yaml."""
    params = load_params()
    train, completion = params.train, params.completion
    loop_args = {
        "in_channels": input_channels("rgb"),
        "base_width": train.base_width,
        "depth": train.depth,
        "separable": False,
    }
    completion_args = {
        "in_channels": input_channels("completion", completion.use_rgb),
        "base_width": completion.base_width,
        "depth": completion.depth,
        "separable": completion.separable,
    }
    guided = params.guided
    guided_args = {
        "in_channels": GUIDED_CHANNELS,
        "out_channels": GUIDED_OUTPUTS,
        "base_width": guided.base_width,
        "depth": guided.depth,
        "separable": guided.separable,
    }
    return loop_args, completion_args, guided_args


def summary(rows: list[Row]) -> dict[str, float]:
    """Batch-1 medians of the rows the speed targets are about (ONNX Runtime for networks)."""

    def batch_1(prefix: str, backend: str) -> float:
        row = next(r for r in rows if r.method.startswith(prefix) and r.backend == backend)
        return row.ms_per_frame[1]

    return {
        "guided_ms": batch_1(GUIDED_ROW, "onnxruntime"),
        "completion_ms": batch_1("completion U-Net", "onnxruntime"),
        "predict_fill_ms": batch_1("predict+fill", "onnxruntime"),
        "nearest_ms": batch_1(NEAREST_ROW, "scipy"),
    }


def benchmark(runs: int = RUNS, size: tuple[int, int] = (WIDTH, HEIGHT)) -> list[Row]:
    """Every row of the main table at ``size`` (width, height), measured in this one process."""
    frames = random_frames(max(BATCHES), size=size)
    measured, _ = frames[0]
    predicted = encode_disparity(np.random.default_rng(SEED + 1).uniform(1, 64, measured.shape))
    if not np.array_equal(fill_loop(measured, predicted), fill_holes(measured, predicted)):
        raise AssertionError("fill_loop and fill_holes disagree")  # the reference must be exact
    rows = [
        Row(
            "fill: per-pixel loop (Algorithm 1)",
            "python",
            {1: functools.partial(fill_loop, measured, predicted)},
        ),
        Row(
            "fill: fill_holes (vectorised)",
            "numpy",
            {1: functools.partial(fill_holes, measured, predicted)},
        ),
        Row(
            NEAREST_ROW,
            "scipy",
            {batch: functools.partial(nearest_fill, frames[:batch]) for batch in BATCHES},
        ),
    ]
    loop_args, completion_args, guided_args = designs_from_params()
    # the pipeline's loop model, and the paper's base-16 one when params.yaml picks another
    loop_designs = [loop_args] + [PAPER_LOOP] * (loop_args != PAPER_LOOP)
    completion = random_model(COMPLETION_KIND, completion_args, size=size)
    design = design_name(completion_args)
    with tempfile.TemporaryDirectory() as workdir:
        for args in loop_designs:
            rows += network_rows(
                f"predict+fill: loop U-Net {design_name(args)}",
                random_model(LOOP_KIND, args, size=size),
                frames,
                Path(workdir),
                ("eager channels_last", "onnxruntime"),
                BATCHES,
                PREDICT_FILL_TARGET_MS,
            )
        rows += network_rows(
            f"completion U-Net {design}",
            completion,
            frames,
            Path(workdir),
            ("eager contiguous", "eager channels_last", "onnxruntime"),
            BATCHES,
            COMPLETION_TARGET_MS,
        )
        rows += network_rows(
            f"{GUIDED_ROW} {design_name(guided_args)}",
            random_model(
                GUIDED_KIND,
                guided_args,
                extra={"residual_fraction": load_params().guided.residual_fraction},
                size=size,
            ),
            frames,
            Path(workdir),
            ("eager channels_last", "onnxruntime"),
            BATCHES,
            COMPLETION_TARGET_MS,
        )
        measure(rows, runs)
    return rows


def design_name(model_args: dict) -> str:
    kind = "separable" if model_args["separable"] else "dense"
    return f"base {model_args['base_width']} depth {model_args['depth']} {kind}"


@dataclass(frozen=True)
class TrainingData:
    """What ``--tradeoff`` needs to train and score each design as the pipeline does."""

    prepared: Path
    gen0: Path
    target: Path
    loop_model: Path
    epochs: int


def train_and_score(data: TrainingData, model_args: dict, workdir: Path) -> dict:
    """Train one completion design with the pipeline's code and score it on the test split."""
    params = load_params()
    section = params.completion.model_copy(
        update={
            "base_width": model_args["base_width"],
            "depth": model_args["depth"],
            "separable": model_args["separable"],
            "epochs": data.epochs,
        }
    )
    model_path = workdir / f"completion_{len(os.listdir(workdir))}.pt"
    train_completion_unet(
        data.prepared,
        data.gen0,
        data.target,
        model_path,
        config=completion_config(params.model_copy(update={"completion": section})),
        section=section,
        params={"completion": section.plain(), "train": params.train.plain()},
    )
    # timing_frames=1: the speed that counts is measured at 480x320 by this module
    metrics = score_completion(
        data.prepared, data.gen0, data.target, model_path, data.loop_model, timing_frames=1
    )
    torch.set_num_threads(TORCH_THREADS)  # training may leave another thread count
    return {key: metrics[key] for key in SCORED_KEYS if key in metrics}


def tradeoff(
    runs: int = RUNS, data: TrainingData | None = None, size: tuple[int, int] = (WIDTH, HEIGHT)
) -> list[dict]:
    """Params, ms/frame (batch 1) and, with ``data``, accuracy of each completion design.

    All designs are timed together first (round-robin), then each is trained and scored.
    """
    frames = random_frames(1, size=size)
    use_rgb = load_params().completion.use_rgb
    designs = [
        {
            "in_channels": input_channels("completion", use_rgb),
            "base_width": base_width,
            "depth": depth,
            "separable": separable,
        }
        for base_width, depth, separable in TRADEOFF_DESIGNS
    ]
    results = []
    with tempfile.TemporaryDirectory() as workdir:
        rows = [
            network_rows(
                design_name(model_args),
                random_model(COMPLETION_KIND, model_args, size=size),
                frames,
                Path(workdir),
                ("eager channels_last", "onnxruntime"),
                (1,),
                COMPLETION_TARGET_MS,
            )
            for model_args in designs
        ]
        measure([row for pair in rows for row in pair], runs)
        for model_args, (eager, onnx_row) in zip(designs, rows, strict=True):
            result = {
                "design": design_name(model_args),
                "params": eager.params,
                "eager_ms": eager.ms_per_frame[1],
                "ort_ms": onnx_row.ms_per_frame[1],
                "eager_min_ms": eager.min_ms_per_frame[1],
                "ort_min_ms": onnx_row.min_ms_per_frame[1],
            }
            if data is not None:
                result |= train_and_score(data, model_args, Path(workdir))
            results.append(result)
    if data is not None:
        reference = results[0]["accuracy"]
        for result in results:
            result["accuracy_loss"] = reference - result["accuracy"]
    return results


def load_average() -> str:
    """The 1-minute load average over the CPU count: above 1 means others shared the cores."""
    return f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"


def header(runs: int, size: tuple[int, int] = (WIDTH, HEIGHT)) -> str:
    return (
        f"{size[0]}x{size[1]}, torch {torch.__version__} with {torch.get_num_threads()} threads, "
        f"onnxruntime {ort.__version__} with {ORT_THREADS} intra-op threads, "
        f"median of {runs} runs after warm-up, {platform.machine()} at start {load_average()}; "
        "random weights (speed does not depend on them); the machine may be shared, so compare "
        "rows of one run only"
    )


def format_rows(rows: list[Row]) -> str:
    """The main table: median ms per frame (fastest run in brackets) per batch size."""
    lines = [
        f"{'method':<48} {'backend':<20} {'params':>9} "
        + " ".join(f"{f'batch {b} ms (min)':>18}" for b in BATCHES)
        + f" {'target':>10}"
    ]
    for row in rows:
        times = " ".join(
            f"{f'{row.ms_per_frame[b]:.1f} ({row.min_ms_per_frame[b]:.1f})':>18}"
            if b in row.ms_per_frame
            else f"{'-':>18}"
            for b in BATCHES
        )
        params = f"{row.params:>9,}" if row.params is not None else f"{'-':>9}"
        target = "-" if row.target_ms is None else f"<={row.target_ms:g}"
        if row.target_ms is not None:
            met = [b for b, ms in row.ms_per_frame.items() if ms <= row.target_ms]
            target += " ok" if 1 in met else f" b{met[0]} ok" if met else " MISS"
        lines.append(f"{row.method:<48} {row.backend:<20} {params} {times} {target:>10}")
    return "\n".join(lines)


def format_tradeoff(results: list[dict]) -> str:
    """The trade-off table: median ms per frame at batch 1 (fastest run in brackets)."""
    trained = "accuracy" in results[0]
    title = f"{'design':<28} {'params':>9} {'eager ms (min)':>16} {'ORT ms (min)':>16}"
    if trained:
        title += f" {'accuracy':>9} {'loss':>6} {'measured acc':>12} {'hole MAE px':>11}"
    lines = [title]
    for r in results:
        eager = f"{r['eager_ms']:.1f} ({r['eager_min_ms']:.1f})"
        ort_ms = f"{r['ort_ms']:.1f} ({r['ort_min_ms']:.1f})"
        line = f"{r['design']:<28} {r['params']:>9,} {eager:>16} {ort_ms:>16}"
        if trained:
            line += (
                f" {r['accuracy']:>9.2f} {r['accuracy_loss']:>6.2f}"
                f" {r.get('measured_accuracy', float('nan')):>12.2f}"
                f" {r.get('hole_mae_px', float('nan')):>11.2f}"
            )
        lines.append(line)
    lines.append(
        f"target: ORT <= {COMPLETION_TARGET_MS:g} ms/frame"
        + (f", accuracy loss <= {ACCURACY_BUDGET} vs {results[0]['design']}" if trained else "")
    )
    return "\n".join(lines)


def training_data(args: argparse.Namespace) -> TrainingData | None:
    """The trade-off's training inputs when all were given and exist; None for speed only."""
    paths = [args.prepared, args.gen0, args.target]
    if any(path is None for path in paths):
        return None
    missing = [path for path in paths if not path.exists()]
    if missing:
        print(f"bench: {', '.join(map(str, missing))} absent: speed-only trade-off table")
        return None
    if args.loop_model is None or not args.loop_model.is_file():
        raise DepthloopError(
            f"{args.loop_model}: training the trade-off designs scores them with score_completion, "
            "which needs the loop model K (--loop-model models/unet_K.pt)"
        )
    return TrainingData(args.prepared, args.gen0, args.target, args.loop_model, args.train_epochs)


def save_random_guided(path: Path) -> Path:
    """A guided filler of the params' design with random weights, saved to ``path``."""
    _, _, guided_args = designs_from_params()
    loaded = random_model(GUIDED_KIND, guided_args, extra={"residual_fraction": 0.25})
    save_checkpoint(
        path,
        loaded.model,
        kind=GUIDED_KIND,
        model_args=loaded.model_args,
        target_scale=loaded.target_scale,
        input_size=loaded.input_size,
        params={},
        extra=loaded.extra,
    )
    return path


def native_report(frames: int, size: tuple[int, int], cluster: bool = True) -> dict:
    """The guided filler and the classical fills through ``depthloop fill`` on a tree of
    ``frames`` frames at ``size`` (``tools.native``), and the guided fill on a local Dask
    cluster of 1 and 2 workers when Dask is installed. The guided filler is the pipeline's
    checkpoint when it exists, else random weights (speed does not depend on them)."""
    with tempfile.TemporaryDirectory(prefix="native-model-") as work:
        checkpoint, _ = default_checkpoint("guided")
        if not checkpoint.is_file():
            checkpoint = save_random_guided(Path(work) / "guided.pt")
        guided = ["--method", "guided", "--model", str(checkpoint)]
        # the tree with right views: the default, and the guided filler matching the band again
        stereo = {"stereo_background": ["--method", "stereo_background"], "guided": guided}
        # the same frames without: the guided filler on the left view alone, the plain fills
        left_only = {"guided_left_only": guided, "nearest": ["--method", "nearest"]}
        left_only["background"] = ["--method", "background"]  # the default without right views
        report = {"native_size": f"{size[0]}x{size[1]}", "native_frames": frames}
        report |= {"native_guided_checkpoint": str(checkpoint)}
        report |= native_rows(stereo, frames, size)
        report |= native_rows(left_only, frames, size, right_views=False)
        report["guided_native_pieces_ms"] = guided_pieces(checkpoint, size)
        if cluster and importlib.util.find_spec("distributed") is not None:
            report |= cluster_rows(guided, frames, size)
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="also write the results as JSON")
    parser.add_argument("--runs", type=int, default=RUNS, help="timed runs per row")
    parser.add_argument("--tradeoff", action="store_true", help="time completion designs")
    parser.add_argument("--prepared", type=Path)
    parser.add_argument("--gen0", type=Path)
    parser.add_argument("--target", type=Path, help="generation K the designs learn")
    parser.add_argument("--loop-model", type=Path, help="loop model K (score_completion)")
    parser.add_argument("--train-epochs", type=int, default=3)
    parser.add_argument(
        "--native-frames",
        type=int,
        default=NATIVE_FRAMES,
        help=f"frames of the native-size tree filled through depthloop fill (default "
        f"{NATIVE_FRAMES}; 0 skips it)",
    )
    parser.add_argument(
        "--skip-cluster", action="store_true", help="skip the local Dask cluster rows"
    )
    parser.add_argument(
        "--native-size",
        type=int,
        nargs=2,
        default=NATIVE_SIZE,
        metavar=("WIDTH", "HEIGHT"),
        help=f"size of the native-size tree (default {NATIVE_SIZE[0]} {NATIVE_SIZE[1]})",
    )
    parser.add_argument(
        "--size",
        type=int,
        nargs=2,
        default=(WIDTH, HEIGHT),
        metavar=("WIDTH", "HEIGHT"),
        help=f"frame size (default {WIDTH} {HEIGHT}, the paper's; smaller for a quick check)",
    )
    args = parser.parse_args()
    size = tuple(args.size)
    if min(size) < 16:
        parser.error("--size: width and height must be at least 16 px (the U-Nets halve them)")
    if args.out is not None:  # refused now, not after minutes of timing
        inputs = [args.prepared, args.gen0, args.target, args.loop_model]
        check_stage_outputs(inputs, files=[(args.out, ".json")])
    torch.set_num_threads(TORCH_THREADS)
    setup = header(args.runs, size)
    print(setup)
    if args.tradeoff:
        results = tradeoff(args.runs, training_data(args), size)
        print(format_tradeoff(results))
        report = {"tradeoff": results}
    else:
        rows = benchmark(args.runs, size)
        print(format_rows(rows))
        report = summary(rows) | {"rows": [row.as_dict() for row in rows]}
        if args.native_frames:
            size = tuple(args.native_size)
            native = native_report(args.native_frames, size, not args.skip_cluster)
            print("\n".join(f"{key}: {value}" for key, value in native.items()))
            report |= native
    print(f"at end: {load_average()}")
    if args.out is not None:
        write_json(args.out, {"setup": setup, "end": load_average(), "runs": args.runs} | report)


if __name__ == "__main__":
    run_stage("bench", main)
