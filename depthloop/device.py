"""The torch device a run uses, picked once for training, the fillers and the command line."""

from __future__ import annotations

import os

import torch

from depthloop.errors import DepthloopError

DEVICES = ("auto", "cpu", "cuda")  # what a device setting may name


def pick_device(name: str, setting: str = "device") -> torch.device:
    """The torch device called ``name``: ``cpu``, ``cuda`` or ``auto`` (CUDA when present, else
    CPU); under torchrun each rank takes its local GPU. ``setting`` names where ``name`` came
    from (``params.yaml: train.device``, ``--device``), for the error."""
    if name not in DEVICES:
        raise DepthloopError(f"{setting} is {name!r}: give one of {', '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise DepthloopError(f"{setting} is cuda but no CUDA device is available; use cpu or auto")
    if name == "cpu" or not torch.cuda.is_available():
        return torch.device("cpu")
    return torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
