"""The one training loop: Adam, the paper's image MSE or a masked MSE, per-epoch log, resume, DDP.

Run as one process or under ``torchrun`` (one process per rank). Every world size draws the
same permutation of the training set for a given (seed, epoch), so global batch j holds the
same frames whatever the number of ranks. Rank 0 alone logs and writes files.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler
from tqdm import tqdm

from depthloop.errors import DepthloopError
from depthloop.evaluation.metrics import accuracy
from depthloop.io.outputs import atomic_file
from depthloop.params import PARAMS_FILE

LOG_COLUMNS = ["epoch", "train_loss", "val_loss", "train_accuracy", "val_accuracy"]


@dataclass(frozen=True)
class TrainConfig:
    """The knobs of one training run (from a params.yaml section)."""

    epochs: int
    batch_size: int
    lr: float
    loss: str  # "image": MSE over every pixel (holes are 0 in the target); "masked": valid only
    seed: int
    target_scale: float
    num_workers: int = 0
    device: str = "auto"


def pick_device(name: str) -> torch.device:
    """``auto``: CUDA when present, else CPU; under torchrun each rank takes its local GPU."""
    if name == "cuda" and not torch.cuda.is_available():
        raise DepthloopError("params.yaml: train.device is cuda but no CUDA device is available")
    if name == "cpu" or not torch.cuda.is_available():
        return torch.device("cpu")
    return torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))


def loss_fn(kind: str, predicted: torch.Tensor, target: torch.Tensor, valid: torch.Tensor):
    """MSE over every pixel (``image``) or over valid target pixels only (``masked``)."""
    if kind == "image":
        return torch.mean((predicted - target) ** 2)
    if kind == "masked":
        weight = valid.to(predicted.dtype)
        return torch.sum(weight * (predicted - target) ** 2) / weight.sum().clamp_min(1.0)
    raise ValueError(f"loss must be 'image' or 'masked', got {kind!r}")


def batch_accuracies(predicted: torch.Tensor, target: torch.Tensor, scale: float) -> list[float]:
    """Eq. 3 per image of a batch, in disparity pixels (negative predictions read as 0)."""
    pred = (predicted.detach().float().clamp_min(0) * scale).cpu().numpy()
    true = (target.detach().float() * scale).cpu().numpy()
    return [accuracy(t[0], p[0]) for t, p in zip(true, pred, strict=True)]


def _world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _mean_across_ranks(values: list[float], device: torch.device) -> float:
    """Mean of per-rank lists of finite values, over every rank."""
    finite = [v for v in values if np.isfinite(v)]
    totals = torch.tensor([sum(finite), len(finite)], dtype=torch.float64, device=device)
    if _world()[1] > 1:
        dist.all_reduce(totals)
    return float(totals[0] / totals[1]) if totals[1] > 0 else float("nan")


def resume_key(model_args: dict, config: TrainConfig, data_fingerprint: str) -> str:
    """What a resume file must match to be used: everything but the epoch count."""
    settings = {k: v for k, v in asdict(config).items() if k not in ("epochs", "num_workers")}
    text = json.dumps([model_args, settings, data_fingerprint], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _load_resume(path: Path | None, key: str) -> dict | None:
    if path is None or not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # a resume file cut short by a kill: start over
        return None
    return state if isinstance(state, dict) and state.get("key") == key else None


def train_model(
    model: nn.Module,
    train_set: Dataset,
    val_set: Dataset,
    config: TrainConfig,
    *,
    model_args: dict,
    log_path: Path | None = None,
    resume_path: Path | None = None,
    data_fingerprint: str = "",
    description: str = "train",
) -> list[dict]:
    """Train ``model`` in place; return the per-epoch log (LOG_COLUMNS).

    After each epoch rank 0 writes the log TSV and, with ``resume_path``, a resume file
    (model, optimiser, epoch, log) that a rerun with the same key continues from.
    """
    if not (math.isfinite(config.lr) and config.lr > 0):
        raise DepthloopError(
            f"{PARAMS_FILE}: the learning rate of {description} must be a finite number > 0, "
            f"found {config.lr}"
        )
    rank, world = _world()
    device = pick_device(config.device)
    use_cuda = device.type == "cuda"
    trained = model
    model.to(device)
    if not use_cuda:
        model.to(memory_format=torch.channels_last)
    if world > 1 and use_cuda:
        # each rank sees a slice of the batch: normalise over the whole batch, as one process
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    key = resume_key(model_args, config, data_fingerprint)
    state = _load_resume(resume_path, key)
    log: list[dict] = []
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        log = [dict(zip(LOG_COLUMNS, row, strict=True)) for row in state["log"]]
    net = nn.parallel.DistributedDataParallel(model) if world > 1 else model
    if world > 1 and config.batch_size % world:
        raise DepthloopError(
            f"params.yaml: batch_size {config.batch_size} is not divisible by nproc {world}"
        )
    sampler = DistributedSampler(
        train_set, num_replicas=world, rank=rank, shuffle=True, seed=config.seed, drop_last=False
    )
    val_sampler = DistributedSampler(val_set, num_replicas=world, rank=rank, shuffle=False)
    loader_args = {
        "num_workers": config.num_workers,
        "pin_memory": use_cuda,
        "persistent_workers": config.num_workers > 0,  # no re-fork per epoch
    }
    loader = DataLoader(train_set, config.batch_size // world, sampler=sampler, **loader_args)
    val_loader = DataLoader(val_set, config.batch_size // world, sampler=val_sampler, **loader_args)
    autocast = torch.autocast("cuda", dtype=torch.bfloat16, enabled=use_cuda)

    def to_device(batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = batch["x"].to(device, non_blocking=True)
        if not use_cuda:
            x = x.contiguous(memory_format=torch.channels_last)
        return x, batch["y"].to(device, non_blocking=True), batch["valid"].to(device)

    for epoch in range(len(log) + 1, config.epochs + 1):
        sampler.set_epoch(epoch)
        net.train()
        losses, accuracies = [], []
        bar = tqdm(loader, desc=f"{description} epoch {epoch}/{config.epochs}", disable=rank != 0)
        for step, batch in enumerate(bar, 1):
            x, y, valid = to_device(batch)
            with autocast:
                predicted = net(x)
            loss = loss_fn(config.loss, predicted.float(), y, valid)
            value = loss.item()
            if not math.isfinite(value):
                # a NaN model would be saved and silently fill nothing: stop before any output
                raise DepthloopError(
                    f"{PARAMS_FILE}: {description} diverged, the loss is {value} at epoch "
                    f"{epoch}, batch {step} (lr {config.lr}); nothing was saved; lower the "
                    "learning rate"
                )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(value)
            accuracies += batch_accuracies(predicted, y, config.target_scale)
            bar.set_postfix(loss=f"{value:.4f}")
        net.eval()
        val_losses, val_accuracies = [], []
        with torch.no_grad(), autocast:
            for batch in val_loader:
                x, y, valid = to_device(batch)
                predicted = net(x).float()
                val_losses.append(loss_fn(config.loss, predicted, y, valid).item())
                val_accuracies += batch_accuracies(predicted, y, config.target_scale)
        row = {
            "epoch": epoch,
            "train_loss": _mean_across_ranks(losses, device),
            "val_loss": _mean_across_ranks(val_losses, device),
            "train_accuracy": _mean_across_ranks(accuracies, device),
            "val_accuracy": _mean_across_ranks(val_accuracies, device),
        }
        log.append(row)
        if rank == 0:
            if log_path is not None:
                write_log(log_path, log)
            if resume_path is not None:
                with atomic_file(resume_path) as tmp:
                    torch.save(
                        {
                            "key": key,
                            "model": model.state_dict(),
                            "optimizer": optimizer.state_dict(),
                            "log": [[r[c] for c in LOG_COLUMNS] for r in log],
                        },
                        tmp,
                    )
    if model is not trained:
        trained.load_state_dict(model.state_dict())
    trained.to("cpu").to(memory_format=torch.contiguous_format)
    return log


def write_log(path: Path, log: list[dict]) -> None:
    """Write the per-epoch log as TSV (what ``dvc plots`` draws)."""
    lines = ["\t".join(LOG_COLUMNS)]
    lines += [
        "\t".join(f"{row[c]:.6g}" if c != "epoch" else str(row[c]) for c in LOG_COLUMNS)
        for row in log
    ]
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def read_log(path: Path) -> list[dict]:
    """Read a log TSV written by ``write_log``."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split("\t")
    return [
        {
            key: int(value) if key == "epoch" else float(value)
            for key, value in zip(header, line.split("\t"), strict=True)
        }
        for line in lines[1:]
    ]
