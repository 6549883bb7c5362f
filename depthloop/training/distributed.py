"""Data-parallel launch: re-run a training stage under torchrun, and join its process group."""

from __future__ import annotations

import os
import shutil
import sys

import torch
import torch.distributed as dist

from depthloop.errors import DepthloopError


def relaunch_under_torchrun(module: str, nproc: int) -> None:
    """With ``nproc > 1`` and not yet under torchrun, replace this process by torchrun."""
    if nproc <= 1 or "LOCAL_RANK" in os.environ:
        return
    torchrun = shutil.which("torchrun")
    if torchrun is None:
        raise DepthloopError("train.nproc > 1 needs torchrun on PATH (activate the venv)")
    # "--" ends torchrun's own options: without it torchrun's parser reads the stage's
    # options too and rejects e.g. --log as an ambiguous prefix of its --log-dir
    args = [torchrun, "--standalone", f"--nproc-per-node={nproc}", "-m", "--", module]
    args += sys.argv[1:]
    sys.stdout.flush()
    os.execv(torchrun, args)


def init_process_group() -> None:
    """Join the torchrun process group (NCCL on GPU, gloo on CPU); no-op for one process."""
    if "LOCAL_RANK" not in os.environ or dist.is_initialized():
        return
    backend = "nccl" if torch.cuda.is_available() else "gloo"
    if backend == "nccl":
        torch.cuda.set_device(int(os.environ["LOCAL_RANK"]))
    dist.init_process_group(backend)


def is_main_process() -> bool:
    """Rank 0, or the only process."""
    return not dist.is_initialized() or dist.get_rank() == 0


def shutdown() -> None:
    """Leave the process group, if any."""
    if dist.is_initialized():
        dist.destroy_process_group()
