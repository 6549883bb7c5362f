"""``train@k`` of the paper's loop (Algorithm 2): the monocular U-Net, RGB -> generation k-1."""

from __future__ import annotations

from pathlib import Path

from depthloop.network.checkpoint import LOOP_KIND
from depthloop.network.encodings import input_channels
from depthloop.training.fit import train_unet
from depthloop.training.trainer import TrainConfig


def train_disparity_unet(
    prepared: Path,
    target: Path,
    model_path: Path,
    *,
    config: TrainConfig,
    base_width: int,
    depth: int,
    params: dict,
    log_path: Path | None = None,
    resume_path: Path | None = None,
    description: str = "train",
) -> list[dict]:
    """Train left RGB -> ``target`` generation (the loop's monocular U-Net) and save it."""
    model_args = {
        "in_channels": input_channels("rgb"),
        "out_channels": 1,
        "base_width": base_width,
        "depth": depth,
        "separable": False,
    }
    return train_unet(
        prepared,
        target,
        model_path,
        kind=LOOP_KIND,
        model_args=model_args,
        dataset_args={"model_input": "rgb"},
        config=config,
        params=params,
        log_path=log_path,
        resume_path=resume_path,
        description=description,
    )
