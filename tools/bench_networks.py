"""Random-weight networks of the pipeline's designs (``params.yaml``) and the rows that time
them filling frames, in torch eager and ONNX Runtime. Weights are random: the time of a
forward pass does not depend on them. Used by ``tools.network_speed``, ``tools.tradeoff`` and
``tools.native``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from depthloop.fill.algorithm1 import fill_holes
from depthloop.fill.inference import run_network
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.learned.encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.learned.guided import guided_result, network_input, residual_fraction_of
from depthloop.network.checkpoint import GUIDED_KIND, LOOP_KIND, LoadedModel, save_checkpoint
from depthloop.network.encodings import completion_input, input_channels, rgb_input
from depthloop.network.export import export_onnx, ort_session, run_onnx, run_onnx_raw
from depthloop.network.unet import UNet
from depthloop.params import load_params
from tools.bench_common import ORT_THREADS, Row

WIDTH, HEIGHT = 480, 320  # the paper's model resolution
HOLE_FRACTION = 0.575  # Cityscapes' mean share of invalid pixels (SPEC, Appendix A)
SEED = 0
COMPLETION_TARGET_MS = 19.0  # the paper's completion time per frame
# the guided filler's own target at 480x320, its input preparation included (docs/speed.md)
GUIDED_TARGET_MS = 30.0
MIN_SIZE_PX = 16  # the U-Nets halve their input: narrower frames cannot run


def checked_size(parser: argparse.ArgumentParser, size: list[int]) -> tuple[int, int]:
    """``--size`` as (width, height), refused below what the U-Nets take."""
    if min(size) < MIN_SIZE_PX:
        parser.error(
            f"--size: width and height must be at least {MIN_SIZE_PX} px (the U-Nets halve them)"
        )
    return size[0], size[1]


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


def design_name(model_args: dict) -> str:
    kind = "separable" if model_args["separable"] else "dense"
    return f"base {model_args['base_width']} depth {model_args['depth']} {kind}"


def designs_from_params() -> tuple[dict, dict, dict]:
    """model_args of the pipeline's loop, completion and guided networks, from params.yaml."""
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


def batched(inputs: list[np.ndarray]) -> np.ndarray:
    """(N, C, H, W) of N inputs (C, H, W): one input as a view, as ``NetworkRunner`` passes a
    frame to the network, several stacked into one copy."""
    return inputs[0][None] if len(inputs) == 1 else np.stack(inputs)


def network_batch(loaded: LoadedModel, frames: list) -> np.ndarray:
    """The (N, C, H, W) input of the frames: RGB for the loop model, codes + mask otherwise."""
    if loaded.kind == LOOP_KIND:
        return batched([rgb_input(rgb) for _, rgb in frames])
    return batched([completion_input(measured, loaded.target_scale) for measured, _ in frames])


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
        raw = network(batched([x for x, _, _ in inputs]))
        return [
            guided_result(measured, candidates, out, scale, residual_fraction)[0]
            for (measured, _), (_, candidates, scale), out in zip(frames, inputs, raw, strict=True)
        ]

    return fill_frames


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


def layout_copy(loaded: LoadedModel, memory_format: torch.memory_format) -> LoadedModel:
    """A copy of ``loaded`` whose weights are in ``memory_format``."""
    # Module.to takes memory_format (torch's docs); its type stubs do not list it
    model = copy.deepcopy(loaded.model).to(memory_format=memory_format)  # type: ignore[call-overload]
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
        calls: dict[int, Callable[[], object]] = {
            batch: functools.partial(fn, frames[:batch]) for batch in batches
        }
        rows.append(Row(name, backend, calls, target_ms, parameter_count(loaded)))
    return rows
