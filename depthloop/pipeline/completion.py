"""The paper's completion network: a second U-Net, generation 0 (+ mask, + RGB) -> generation K.

The paper's fast path: one network pass replaces predict-then-fill for new frames. Scores it on
the test split (``metrics/completion.json``) and times it against predict+fill in the same run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from depthloop.evaluation.metrics import score_frame, summarise
from depthloop.evaluation.timing import median_ms
from depthloop.fill.inference import complete, predict_then_fill, run_network
from depthloop.io.cityscapes import (
    Frame,
    encode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND, load_checkpoint
from depthloop.network.encodings import completion_input, input_channels
from depthloop.params import CompletionParams, Params
from depthloop.pipeline.scoring import SCORED_SPLIT, score_inputs
from depthloop.training.fit import train_unet
from depthloop.training.trainer import TrainConfig

HIDDEN_TARGET = "hidden_measurements"  # completion.target: learn measured pixels hidden from it
HIDE_OFFSET = 1  # a training frame borrows the hole shape of the next training frame


def train_completion_unet(
    prepared: Path,
    gen0: Path,
    target: Path,
    model_path: Path,
    *,
    config: TrainConfig,
    section: CompletionParams,
    params: dict,
    log_path: Path | None = None,
    resume_path: Path | None = None,
) -> list[dict]:
    """Train generation 0 (+ mask, + RGB) -> ``target`` on train, validate on val, save.

    ``section`` is the completion section of params.yaml (the network's shape and input).
    """
    model_args = {
        "in_channels": input_channels("completion", section.use_rgb),
        "out_channels": 1,
        "base_width": section.base_width,
        "depth": section.depth,
        "separable": section.separable,
    }
    self_supervised = section.target == HIDDEN_TARGET
    dataset_args = {
        "model_input": "completion",
        "measured_root": gen0,
        "use_rgb": section.use_rgb,
        "hide_offset": HIDE_OFFSET if self_supervised else 0,
    }
    return train_unet(
        prepared,
        gen0 if self_supervised else target,
        model_path,
        kind=COMPLETION_KIND,
        model_args=model_args,
        dataset_args=dataset_args,
        config=config,
        params=params,
        extra={"use_rgb": section.use_rgb},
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
    loaded = load_checkpoint(model_path, COMPLETION_KIND)
    loop = load_checkpoint(loop_model_path, LOOP_KIND)
    use_rgb = bool(loaded.extra.get("use_rgb", False))
    frames: list[Frame] = read_frame_index(prepared / "frames.csv", [SCORED_SPLIT])
    rows: list[dict[str, float]] = []
    timing_inputs: list[tuple[np.ndarray, np.ndarray]] = []  # (measured codes, RGB)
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


def completion_config(params: Params) -> TrainConfig:
    """The completion network's TrainConfig: its own section, the loop's scale and device."""
    section, train = params.completion, params.train
    return TrainConfig(
        epochs=section.epochs,
        batch_size=section.batch_size,
        lr=section.lr,
        # the paper's image loss on generation K; the self-supervised target scores hidden
        # pixels only
        loss="masked" if section.target == HIDDEN_TARGET else "image",
        seed=section.seed,
        target_scale=train.target_scale,
        num_workers=train.num_workers,
        device=train.device,
    )
