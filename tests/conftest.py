"""Shared fixtures: a tiny Cityscapes tree built in code (no downloads, no rendering)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from depthloop.io.cityscapes import Camera, Frame, encode_disparity, frame_path, write_png

TINY_WIDTH, TINY_HEIGHT = 48, 32
TINY_CAMERA = Camera(baseline=0.209, fx=53.0, fy=53.0, u0=24.0, v0=16.0)


def save_tiny_checkpoint(
    path: Path, model, kind: str, model_args: dict, input_size: tuple, target_scale: float
) -> Path:
    """Save a test model as the stages do (completion checkpoints without RGB)."""
    from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, save_checkpoint

    extra = {"use_rgb": False} if kind == COMPLETION_KIND else {}
    if kind == GUIDED_KIND:
        extra = {"residual_fraction": 0.25}
    save_checkpoint(
        path,
        model,
        kind=kind,
        model_args=model_args,
        target_scale=target_scale,
        input_size=input_size,
        params={},
        extra=extra,
    )
    return path


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def tiny_frame_arrays(seed: int, width: int = TINY_WIDTH, height: int = TINY_HEIGHT):
    """RGB, measured codes (about half holes) and ground-truth codes of a sloped plane."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    truth = 2.0 + 0.1 * ys + 0.02 * xs + seed % 3
    rgb = np.clip(
        np.stack([truth * 20, xs * 5, ys * 7], -1) + rng.normal(0, 5, (height, width, 3)), 0, 255
    ).astype(np.uint8)
    holes = rng.random((height, width)) < 0.5
    measured = encode_disparity(truth + rng.normal(0, 0.1, truth.shape), ~holes)
    return rgb, measured, encode_disparity(truth)


def write_tiny_tree(
    root: Path, counts: dict[str, int], with_right: bool = True, with_ground_truth: bool = True
) -> list[Frame]:
    """A Cityscapes tree under ``root`` with ``counts[split]`` frames per split."""
    frames = []
    for split_index, (split, count) in enumerate(counts.items()):
        for i in range(count):
            frame = Frame(split, f"city{split_index}", 0, i)
            rgb, measured, truth = tiny_frame_arrays(10 * split_index + i)
            write_png(frame_path(root, "leftImg8bit", frame), rgb)
            if with_right:
                write_png(frame_path(root, "rightImg8bit", frame), rgb)
            write_png(frame_path(root, "disparity", frame), measured)
            if with_ground_truth:
                write_png(frame_path(root, "disparity_gt", frame), truth)
            path = frame_path(root, "camera", frame)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(TINY_CAMERA.to_dict()))
            frames.append(frame)
    return frames


@pytest.fixture
def tiny_tree(tmp_path) -> tuple[Path, list[Frame]]:
    root = tmp_path / "cityscapes"
    return root, write_tiny_tree(root, {"train": 4, "val": 2, "test": 2})


@pytest.fixture
def prepared_tree(tiny_tree, tmp_path):
    """The tiny tree through the prepare stage at 32x16: (prepared, gen_0, metrics)."""
    from depthloop.pipeline.prepare import prepare

    root, _ = tiny_tree
    prepared, gen0 = tmp_path / "prepared", tmp_path / "gen_0"
    metrics = prepare(
        root,
        prepared,
        gen0,
        tmp_path / "panels",
        splits=["train", "val", "test"],
        width=32,
        height=16,
        resize="nearest",
        panels=1,
    )
    return prepared, gen0, metrics
