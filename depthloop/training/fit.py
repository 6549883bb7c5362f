"""Train a U-Net on a prepared tree (train split, validated on val) and save its checkpoint.

Both of the paper's networks go through ``train_unet``: what differs is the model's
constructor args and what the dataset feeds it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch

from depthloop.data.dataset import FrameDataset
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import frame_path, read_frame_index
from depthloop.network.checkpoint import save_checkpoint
from depthloop.network.unet import UNet
from depthloop.params import TrainParams
from depthloop.training.distributed import is_main_process
from depthloop.training.trainer import TrainConfig, train_model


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


def train_config(section: TrainParams) -> TrainConfig:
    """The TrainConfig of params.yaml's ``train`` section."""
    return TrainConfig(
        epochs=section.epochs,
        batch_size=section.batch_size,
        lr=section.lr,
        loss=section.loss,
        seed=section.seed,
        target_scale=section.target_scale,
        num_workers=section.num_workers,
        device=section.device,
    )
