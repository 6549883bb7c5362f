"""Train a U-Net on a prepared tree (train split, validated on val) and save its checkpoint.

Both of the paper's networks go through ``train_unet``: what differs is the model's
constructor args and what the dataset feeds it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils.data import ConcatDataset, Dataset

from depthloop.data.dataset import FrameDataset
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import frame_path, read_frame_index
from depthloop.network.checkpoint import save_checkpoint
from depthloop.network.unet import UNet
from depthloop.params import TrainParams
from depthloop.training.distributed import is_main_process
from depthloop.training.trainer import Objective, TrainConfig, train_model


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
    val_dataset_args: dict | None = None,
    dataset_class: Callable[..., Dataset] = FrameDataset,
    objective: Objective | None = None,
    keep_best: bool = False,
    extra_trees: tuple[Path, ...] = (),
) -> list[dict]:
    """Train a UNet(**model_args) to reproduce ``target`` on the train split, validate on val,
    and save it as a ``kind`` checkpoint.

    ``extra_trees``: more Cityscapes trees (each with a ``frames.csv`` of train and val frames,
    its own measured ``disparity/`` and targets) whose frames join both splits, read by
    ``dataset_class`` with ``measured_root`` and ``target_root`` set to the tree.

    ``dataset_class(frames, prepared, target_scale=..., target_root=target, **dataset_args)``
    says what the network reads and learns (``val_dataset_args`` override it for validation);
    ``objective`` and ``keep_best`` go to ``train_model`` (default: the paper's MSE, last epoch).
    """
    trees = [(prepared, target, dataset_args)] + [
        (tree, tree, dataset_args | {"measured_root": tree}) for tree in extra_trees
    ]
    parts: list[list[Dataset]] = [[], []]  # train, val
    targets = []
    for root, target_root, args in trees:
        frames = read_frame_index(root / "frames.csv")
        subsets = [[f for f in frames if f.split == split] for split in ("train", "val")]
        if not all(subsets):
            raise DepthloopError(f"{root / 'frames.csv'}: needs train and val frames")
        val_args = args | (val_dataset_args or {})
        for part, subset, split_args in zip(parts, subsets, (args, val_args), strict=True):
            part.append(
                dataset_class(
                    subset,
                    root,
                    target_scale=config.target_scale,
                    target_root=target_root,
                    **split_args,
                )
            )
        targets += [frame_path(target_root, "disparity", f) for f in subsets[0] + subsets[1]]
    train_set, val_set = (part[0] if len(part) == 1 else ConcatDataset(part) for part in parts)
    torch.manual_seed(config.seed)
    model = UNet(**model_args)
    log = train_model(
        model,
        train_set,
        val_set,
        config,
        model_args=model_args,
        objective=objective,
        keep_best=keep_best,
        log_path=log_path,
        resume_path=resume_path,
        data_fingerprint=fingerprint(targets),
        description=description,
    )
    if is_main_process():
        height, width = train_set[0]["x"].shape[1:]
        save_checkpoint(
            model_path,
            model,
            kind=kind,
            model_args=model_args,
            target_scale=config.target_scale,
            input_size=(int(width), int(height)),
            params=params,
            extra=(extra or {}) | final_scores(log, keep_best),
        )
        if resume_path is not None:
            resume_path.unlink(missing_ok=True)
    return log


def final_scores(log: list[dict], keep_best: bool) -> dict:
    """What a checkpoint records of its log: the last epoch's val score, or the kept epoch's."""
    score = [column for column in log[0] if column.startswith("val_") and column != "val_loss"][0]
    if not keep_best:
        return {f"final_{score}": log[-1][score]}
    best = min(log, key=lambda row: row["val_loss"])
    return {"best_epoch": best["epoch"], f"best_{score}": best[score]}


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
