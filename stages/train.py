"""``train@k``: the monocular U-Net, left RGB -> generation k-1 (Algorithm 2, one round)."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import torch

from stages.checkpoint import save_checkpoint
from stages.cityscapes import frame_path, read_frame_index
from stages.dataset import FrameDataset, input_channels
from stages.distributed import (
    init_process_group,
    is_main_process,
    relaunch_under_torchrun,
    shutdown,
)
from stages.errors import DepthloopError, run_stage
from stages.params import load_params
from stages.training import TrainConfig, train_model
from stages.unet import UNet

KIND = "disparity_unet"


def fingerprint(paths: list[Path]) -> str:
    """Content hash of a set of files (a resume file is only valid for the same targets)."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def train_unet(
    prepared: Path,
    target: Path,
    model_path: Path,
    *,
    kind: str,
    model_args: dict,
    dataset_args: dict,
    config: TrainConfig,
    params: dict,
    extra: dict | None = None,
    log_path: Path | None = None,
    resume_path: Path | None = None,
    description: str = "train",
) -> list[dict]:
    """Train a UNet(**model_args) to reproduce ``target`` on the train split, validate on val,
    and save it as a ``kind`` checkpoint; ``dataset_args`` say what the network reads."""
    frames = read_frame_index(prepared / "frames.csv")
    subsets = [[f for f in frames if f.split == split] for split in ("train", "val")]
    if not all(subsets):
        raise DepthloopError(f"{prepared / 'frames.csv'}: needs train and val frames")
    datasets = [
        FrameDataset(
            subset, prepared, target_scale=config.target_scale, target_root=target, **dataset_args
        )
        for subset in subsets
    ]
    torch.manual_seed(config.seed)
    model = UNet(**model_args)
    targets = [frame_path(target, "disparity", f) for f in subsets[0] + subsets[1]]
    log = train_model(
        model,
        *datasets,
        config,
        model_args=model_args,
        log_path=log_path,
        resume_path=resume_path,
        data_fingerprint=fingerprint(targets),
        description=description,
    )
    if is_main_process():
        height, width = datasets[0][0]["x"].shape[1:]
        save_checkpoint(
            model_path,
            model,
            kind=kind,
            model_args=model_args,
            target_scale=config.target_scale,
            input_size=(int(width), int(height)),
            params=params,
            extra=(extra or {}) | {"final_val_accuracy": log[-1]["val_accuracy"]},
        )
        if resume_path is not None:
            resume_path.unlink(missing_ok=True)
    return log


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
        kind=KIND,
        model_args=model_args,
        dataset_args={"model_input": "rgb"},
        config=config,
        params=params,
        log_path=log_path,
        resume_path=resume_path,
        description=description,
    )


def train_config(section: dict) -> TrainConfig:
    """The TrainConfig of a params.yaml training section."""
    return TrainConfig(
        epochs=section["epochs"],
        batch_size=section["batch_size"],
        lr=float(section["lr"]),
        loss=section.get("loss", "image"),
        seed=section["seed"],
        target_scale=float(section.get("target_scale", 32.0)),
        num_workers=section.get("num_workers", 0),
        device=section.get("device", "auto"),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True, help="loop iteration")
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--target", type=Path, required=True, help="generation k-1")
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--resume", type=Path, help="per-epoch resume file")
    args = parser.parse_args()
    params = load_params()
    section = params["train"]
    relaunch_under_torchrun("stages.train", section["nproc"])
    init_process_group()
    try:
        train_disparity_unet(
            args.prepared,
            args.target,
            args.model,
            config=train_config(section),
            base_width=section["base_width"],
            depth=section["depth"],
            params={"train": section, "k": args.k},
            log_path=args.log,
            resume_path=args.resume,
            description=f"train@{args.k}",
        )
    finally:
        shutdown()


if __name__ == "__main__":
    run_stage("train", main)
