"""The one training loop: Adam, the paper's image MSE or a masked MSE, per-epoch log, resume, DDP.

Run as one process or under ``torchrun`` (one process per rank). Every world size draws the
same permutation of the training set for a given (seed, epoch), so global batch j holds the
same frames whatever the number of ranks. Rank 0 alone logs and writes files.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler
from tqdm import tqdm

from depthloop.accuracy import accuracy
from depthloop.device import pick_device
from depthloop.errors import DepthloopError
from depthloop.io.atomic import atomic_file
from depthloop.params import PARAMS_FILE


def log_columns(score_name: str) -> list[str]:
    """The per-epoch log's columns for an objective whose per-image score is ``score_name``."""
    return ["epoch", "train_loss", "val_loss", f"train_{score_name}", f"val_{score_name}"]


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
    # "constant": Adam at lr throughout (the paper); "one_cycle": warm up to lr over the first
    # ONE_CYCLE_WARMUP of the steps, then anneal to ~0 (for short runs of a residual network)
    schedule: str = "constant"


ONE_CYCLE_WARMUP = 0.15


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


class Objective(Protocol):
    """What a training run minimises and the per-image score it logs."""

    @property
    def score_name(self) -> str:
        """Log columns train_<score_name>, val_<score_name>."""
        ...

    def loss(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor: ...

    def scores(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> list[float]: ...


@dataclass(frozen=True)
class DisparityMSE:
    """The paper's objective: MSE to the target disparity (``loss_fn``), Eq. 3 logged."""

    kind: str  # image | masked
    target_scale: float
    score_name: str = "accuracy"

    def loss(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return loss_fn(self.kind, output.float(), batch["y"], batch["valid"])

    def scores(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> list[float]:
        return batch_accuracies(output, batch["y"], self.target_scale)


def learning_rate_schedule(
    config: TrainConfig, optimizer: torch.optim.Optimizer, steps_per_epoch: int
) -> torch.optim.lr_scheduler.LRScheduler | None:
    """The per-step learning-rate schedule of ``config.schedule`` (None: constant)."""
    if config.schedule == "constant":
        return None
    if config.schedule == "one_cycle":
        return torch.optim.lr_scheduler.OneCycleLR(
            optimizer,
            max_lr=config.lr,
            total_steps=config.epochs * steps_per_epoch,
            pct_start=ONE_CYCLE_WARMUP,
        )
    raise ValueError(f"schedule must be 'constant' or 'one_cycle', got {config.schedule!r}")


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
    # a constant rate continues to any epoch count; a schedule is laid out over all epochs
    ignored = ("epochs", "num_workers") if config.schedule == "constant" else ("num_workers",)
    settings = {k: v for k, v in asdict(config).items() if k not in ignored}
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


@dataclass
class _Run:
    """What the epochs of one ``train_model`` run share."""

    model: nn.Module  # the module trained (SyncBatchNorm-converted on several GPUs)
    net: nn.Module  # ``model``, or its DistributedDataParallel wrapper
    objective: Objective
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler | None
    sampler: DistributedSampler
    loader: DataLoader
    val_loader: DataLoader
    device: torch.device
    config: TrainConfig
    description: str
    rank: int

    @property
    def use_cuda(self) -> bool:
        return self.device.type == "cuda"

    def autocast(self) -> torch.autocast:
        return torch.autocast("cuda", dtype=torch.bfloat16, enabled=self.use_cuda)

    def to_device(self, batch: dict) -> dict[str, torch.Tensor]:
        """A batch's tensors on the device (channels-last input on a CPU)."""
        moved = {
            name: value.to(self.device, non_blocking=True)
            for name, value in batch.items()
            if isinstance(value, torch.Tensor)
        }
        if not self.use_cuda:
            moved["x"] = moved["x"].contiguous(memory_format=torch.channels_last)
        return moved


def _loaders(
    train_set: Dataset, val_set: Dataset, config: TrainConfig, rank: int, world: int, cuda: bool
) -> tuple[DistributedSampler, DataLoader, DataLoader]:
    """This rank's shuffled training batches (and their sampler) and its validation batches."""
    if world > 1 and config.batch_size % world:
        raise DepthloopError(
            f"params.yaml: batch_size {config.batch_size} is not divisible by nproc {world}"
        )
    sampler: DistributedSampler[int] = DistributedSampler(
        train_set, num_replicas=world, rank=rank, shuffle=True, seed=config.seed, drop_last=False
    )
    val_sampler: DistributedSampler[int] = DistributedSampler(
        val_set, num_replicas=world, rank=rank, shuffle=False
    )

    def batches(dataset: Dataset, indices: DistributedSampler[int]) -> DataLoader:
        """This rank's share of each batch of ``dataset``."""
        return DataLoader(
            dataset,
            config.batch_size // world,
            sampler=indices,
            num_workers=config.num_workers,
            pin_memory=cuda,
            persistent_workers=config.num_workers > 0,  # no re-fork per epoch
            # a dataset whose items hold several samples (GuidedDataset's crops) flattens them
            collate_fn=getattr(dataset, "collate", None),
        )

    return sampler, batches(train_set, sampler), batches(val_set, val_sampler)


def _train_epoch(run: _Run, epoch: int) -> tuple[list[float], list[float]]:
    """One pass over this rank's training batches: each batch's loss, and the scores."""
    config, description = run.config, run.description
    run.sampler.set_epoch(epoch)
    run.net.train()
    losses: list[float] = []
    scores: list[float] = []
    bar = tqdm(
        run.loader, desc=f"{description} epoch {epoch}/{config.epochs}", disable=run.rank != 0
    )
    for step, batch in enumerate(bar, 1):
        batch = run.to_device(batch)
        with run.autocast():
            predicted = run.net(batch["x"])
        loss = run.objective.loss(predicted, batch)
        value = loss.item()
        if not math.isfinite(value):
            # a NaN model would be saved and silently fill nothing: stop before any output
            raise DepthloopError(
                f"{PARAMS_FILE}: {description} diverged, the loss is {value} at epoch "
                f"{epoch}, batch {step} (lr {config.lr}); nothing was saved; lower the "
                "learning rate"
            )
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        run.optimizer.step()
        if run.scheduler is not None:
            run.scheduler.step()
        losses.append(value)
        scores += run.objective.scores(predicted, batch)
        bar.set_postfix(loss=f"{value:.4f}")
    return losses, scores


def _validate(run: _Run) -> tuple[list[float], list[float]]:
    """This rank's validation batches: each batch's loss, and the scores."""
    run.net.eval()
    losses: list[float] = []
    scores: list[float] = []
    with torch.no_grad(), run.autocast():
        for batch in run.val_loader:
            batch = run.to_device(batch)
            predicted = run.net(batch["x"]).float()
            losses.append(run.objective.loss(predicted, batch).item())
            scores += run.objective.scores(predicted, batch)
    return losses, scores


def train_model(
    model: nn.Module,
    train_set: Dataset,
    val_set: Dataset,
    config: TrainConfig,
    *,
    model_args: dict,
    objective: Objective | None = None,
    keep_best: bool = False,
    log_path: Path | None = None,
    resume_path: Path | None = None,
    data_fingerprint: str = "",
    description: str = "train",
    on_epoch: Callable[[dict[str, torch.Tensor], list[dict]], None] | None = None,
) -> list[dict]:
    """Train ``model`` in place; return the per-epoch log (``log_columns``).

    ``objective`` defaults to the paper's MSE of ``config.loss``. With ``keep_best`` the model
    ends with the weights of the epoch of lowest validation loss (early stopping on val),
    otherwise with the last epoch's. After each epoch rank 0 writes the log TSV and, with
    ``resume_path``, a resume file (model, optimiser, epoch, log) that a rerun with the same key
    continues from, and calls ``on_epoch(weights, log)`` with the weights the model would end
    with if training stopped there (the best epoch's with ``keep_best``): a command saves its
    last good model that way.
    """
    if not (math.isfinite(config.lr) and config.lr > 0):
        raise DepthloopError(
            f"{PARAMS_FILE}: the learning rate of {description} must be a finite number > 0, "
            f"found {config.lr}"
        )
    objective = objective or DisparityMSE(config.loss, config.target_scale)
    columns = log_columns(objective.score_name)
    rank, world = _world()
    device = pick_device(config.device, "params.yaml: train.device")
    use_cuda = device.type == "cuda"
    trained = model
    model.to(device)
    if not use_cuda:
        model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stub omits Module.to(memory_format=...), documented
    if world > 1 and use_cuda:
        # each rank sees a slice of the batch: normalise over the whole batch, as one process
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    key = resume_key(model_args, config, data_fingerprint)
    state = _load_resume(resume_path, key)
    log: list[dict] = []
    best: dict | None = None  # weights of the epoch with the lowest val loss (keep_best)
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        log = [dict(zip(columns, row, strict=True)) for row in state["log"]]
        best = state.get("best")
    net = nn.parallel.DistributedDataParallel(model) if world > 1 else model
    sampler, loader, val_loader = _loaders(train_set, val_set, config, rank, world, use_cuda)
    scheduler = learning_rate_schedule(config, optimizer, len(loader))
    if scheduler is not None and state is not None:
        scheduler.load_state_dict(state["scheduler"])
    run = _Run(
        *(model, net, objective, optimizer, scheduler, sampler, loader, val_loader, device),
        *(config, description, rank),
    )
    for epoch in range(len(log) + 1, config.epochs + 1):
        losses, scores = _train_epoch(run, epoch)
        val_losses, val_scores = _validate(run)
        means = [_mean_across_ranks(values, device) for values in (losses, val_losses)]
        means += [_mean_across_ranks(values, device) for values in (scores, val_scores)]
        row = dict(zip(columns, [epoch, *means], strict=True))
        log.append(row)
        if keep_best and (best is None or row["val_loss"] < best["val_loss"]):
            weights = {name: value.detach().clone() for name, value in model.state_dict().items()}
            best = {"epoch": epoch, "val_loss": row["val_loss"], "model": weights}
        if rank == 0:
            if log_path is not None:
                write_log(log_path, log)
            if resume_path is not None:
                resume = {
                    "key": key,
                    "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    **({"scheduler": scheduler.state_dict()} if scheduler is not None else {}),
                    "log": [[r[c] for c in columns] for r in log],
                }
                with atomic_file(resume_path) as tmp:
                    torch.save(resume | ({"best": best} if keep_best else {}), tmp)
            if on_epoch is not None:
                on_epoch(best["model"] if keep_best and best else model.state_dict(), log)
    if keep_best and best is not None:
        model.load_state_dict(best["model"])
    if model is not trained:
        trained.load_state_dict(model.state_dict())
    trained.to("cpu").to(memory_format=torch.contiguous_format)  # type: ignore[call-overload]  # torch's stub omits Module.to(memory_format=...), documented
    return log


def write_log(path: Path, log: list[dict]) -> None:
    """Write the per-epoch log as TSV (what ``dvc plots`` draws)."""
    columns = list(log[0])
    lines = ["\t".join(columns)]
    lines += [
        "\t".join(f"{row[c]:.6g}" if c != "epoch" else str(row[c]) for c in columns) for row in log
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
