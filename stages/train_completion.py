"""``train_completion``: a second U-Net, generation 0 (+ mask, + RGB optionally) -> generation K.

The paper's fast path: one network pass replaces predict-then-fill for new frames. Scores it on
the test split (``metrics/completion.json``) and times it against predict+fill in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from stages.checkpoint import LoadedModel, load_checkpoint
from stages.cityscapes import (
    Frame,
    encode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from stages.dataset import completion_input, input_channels, rgb_input
from stages.distributed import (
    init_process_group,
    is_main_process,
    relaunch_under_torchrun,
    shutdown,
)
from stages.errors import run_stage
from stages.fill import SCORED_SPLIT, fill_holes, score_inputs
from stages.metrics import score_frame, summarise
from stages.outputs import write_json
from stages.params import load_params
from stages.predict import run_network
from stages.train import KIND as LOOP_KIND
from stages.train import train_config, train_unet
from stages.training import TrainConfig

KIND = "completion_unet"
HIDDEN_TARGET = "hidden_measurements"  # completion.target: learn measured pixels hidden from it
HIDE_OFFSET = 1  # a training frame borrows the hole shape of the next training frame
WARMUP_RUNS = 3  # untimed calls before timing: first calls allocate and pick kernels


def complete(
    loaded: LoadedModel, measured: np.ndarray, rgb: np.ndarray | None, device: torch.device
) -> np.ndarray:
    """Completion network on one frame's codes; measured pixels come back bit-exact."""
    x = completion_input(measured, loaded.target_scale, rgb)[None]
    predicted = encode_disparity(run_network(loaded, torch.from_numpy(x), device)[0])
    return fill_holes(measured, predicted)


def predict_then_fill(
    loaded: LoadedModel, measured: np.ndarray, rgb: np.ndarray, device: torch.device
) -> np.ndarray:
    """The loop's way for one frame: monocular prediction, then Algorithm 1."""
    x = torch.from_numpy(rgb_input(rgb)[None])
    return fill_holes(measured, encode_disparity(run_network(loaded, x, device)[0]))


def median_ms(fn, inputs: list, runs_per_input: int = 1) -> float:
    """Median wall time of ``fn(*input)`` over the inputs, in ms, after WARMUP_RUNS calls."""
    for _ in range(WARMUP_RUNS):
        fn(*inputs[0])
    times = []
    for args in inputs:
        for _ in range(runs_per_input):
            start = time.perf_counter()
            fn(*args)
            times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def train_completion_unet(
    prepared: Path,
    gen0: Path,
    target: Path,
    model_path: Path,
    *,
    config: TrainConfig,
    section: dict,
    params: dict,
    log_path: Path | None = None,
    resume_path: Path | None = None,
) -> list[dict]:
    """Train generation 0 (+ mask, + RGB) -> ``target`` on train, validate on val, save.

    ``section`` is the completion section of params.yaml (the network's shape and input).
    """
    model_args = {
        "in_channels": input_channels("completion", section["use_rgb"]),
        "out_channels": 1,
        "base_width": section["base_width"],
        "depth": section["depth"],
        "separable": section["separable"],
    }
    self_supervised = section["target"] == HIDDEN_TARGET
    dataset_args = {
        "model_input": "completion",
        "measured_root": gen0,
        "use_rgb": section["use_rgb"],
        "hide_offset": HIDE_OFFSET if self_supervised else 0,
    }
    return train_unet(
        prepared,
        gen0 if self_supervised else target,
        model_path,
        kind=KIND,
        model_args=model_args,
        dataset_args=dataset_args,
        config=config,
        params=params,
        extra={"use_rgb": section["use_rgb"]},
        log_path=log_path,
        resume_path=resume_path,
        description="train_completion",
    )


def score_completion(
    prepared: Path,
    gen0: Path,
    target: Path,
    model_path: Path,
    loop_model_path: Path,
    timing_frames: int,
) -> dict:
    """Test-split metrics of the completion network and its speed against predict+fill."""
    device = torch.device("cpu")
    loaded = load_checkpoint(model_path, KIND)
    loop = load_checkpoint(loop_model_path, LOOP_KIND)
    use_rgb = bool(loaded.extra.get("use_rgb", False))
    frames: list[Frame] = read_frame_index(prepared / "frames.csv", [SCORED_SPLIT])
    rows, timing_inputs = [], []
    for frame in frames:
        measured = read_disparity(frame_path(gen0, "disparity", frame))
        rgb = read_rgb(frame_path(prepared, "leftImg8bit", frame))
        completed = complete(loaded, measured, rgb if use_rgb else None, device)
        # Eq. 3's P^ is the network output; measured pixels are copied back only for the fill
        x = completion_input(measured, loaded.target_scale, rgb if use_rgb else None)[None]
        predicted = encode_disparity(run_network(loaded, torch.from_numpy(x), device)[0])
        generation_k = read_disparity(frame_path(target, "disparity", frame))
        inputs = score_inputs(
            prepared,
            frame,
            target=generation_k,
            predicted=predicted,
            measured=measured,
            filled=completed,
        )
        rows.append(score_frame(inputs))
        if len(timing_inputs) < timing_frames:
            timing_inputs.append((measured, rgb))
    metrics = summarise(rows) | {"frames": len(rows)}
    metrics["ms_per_frame"] = median_ms(
        lambda m, rgb: complete(loaded, m, rgb if use_rgb else None, device), timing_inputs
    )
    metrics["predict_fill_ms_per_frame"] = median_ms(
        lambda m, rgb: predict_then_fill(loop, m, rgb, device), timing_inputs
    )
    metrics["threads"] = torch.get_num_threads()
    return metrics


def completion_config(params: dict) -> TrainConfig:
    """The completion network's TrainConfig: its own section, the loop's scale and device."""
    train = params["train"]
    shared = {key: train[key] for key in ("target_scale", "num_workers", "device")}
    # the paper's image loss on generation K; the self-supervised target scores hidden pixels only
    loss = "masked" if params["completion"]["target"] == HIDDEN_TARGET else "image"
    return train_config(params["completion"] | shared | {"loss": loss})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation K")
    parser.add_argument("--loop-model", type=Path, required=True, help="loop model K (timing)")
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--metrics", type=Path, required=True)
    parser.add_argument("--resume", type=Path)
    args = parser.parse_args()
    params = load_params()
    section = params["completion"]
    relaunch_under_torchrun("stages.train_completion", params["train"]["nproc"])
    init_process_group()
    main_process = is_main_process()
    try:
        train_completion_unet(
            args.prepared,
            args.gen0,
            args.target,
            args.model,
            config=completion_config(params),
            section=section,
            params={"completion": section, "loop": {"final": params["loop"]["final"]}},
            log_path=args.log,
            resume_path=args.resume,
        )
    finally:
        shutdown()
    if main_process:
        metrics = score_completion(
            args.prepared,
            args.gen0,
            args.target,
            args.model,
            args.loop_model,
            section["timing_frames"],
        )
        write_json(args.metrics, metrics)
        print("train_completion: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()))


if __name__ == "__main__":
    run_stage("train_completion", main)
