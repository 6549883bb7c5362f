"""One interface for every way of filling a frame's holes: ``load_filler(path).fill(...)``.

A filler takes a disparity map of any resolution as Cityscapes uint16 codes (``0`` a hole) and,
when it reads one, the left RGB image of the same size; it returns the filled codes with every
measured pixel bit-exact, and a per-pixel confidence when the method gives one. The
``depthloop`` command is a thin layer over these functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from depthloop.errors import DepthloopError, file_error
from depthloop.fill.inference import fill_native, needs_rgb
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    LOOP_KIND,
    LoadedModel,
    load_any_checkpoint,
)
from depthloop.training.trainer import pick_device

FILLER_KINDS = (COMPLETION_KIND, LOOP_KIND)  # checkpoints ``load_filler`` accepts


@dataclass(frozen=True)
class FilledFrame:
    """A filled disparity map and, where the filler gives one, its per-pixel confidence."""

    disparity: np.ndarray  # uint16 codes (H, W); measured pixels exactly as in the input
    confidence: np.ndarray | None = None  # float32 (H, W) in [0, 1]; 1 at measured pixels


@dataclass(frozen=True)
class Filler:
    """A loaded network that fills holes at the input's native resolution."""

    loaded: LoadedModel
    device: torch.device
    resize: str = "nearest"  # how disparity is shrunk to the network's input size

    @property
    def needs_rgb(self) -> bool:
        """Whether ``fill`` needs the left RGB image."""
        return needs_rgb(self.loaded)

    def fill(self, disparity: np.ndarray, rgb: np.ndarray | None = None) -> FilledFrame:
        """Fill the holes of ``disparity`` (uint16 codes); ``rgb`` is the left image, if read."""
        if disparity.dtype != np.uint16 or disparity.ndim != 2:
            raise DepthloopError(
                f"expected uint16 disparity codes (H, W), found {disparity.dtype} "
                f"{disparity.shape}; read the map with depthloop.read_disparity"
            )
        if self.needs_rgb and rgb is None:
            raise DepthloopError(
                f"the {self.loaded.kind} filler reads the left RGB image: pass rgb"
            )
        if rgb is not None and rgb.shape[:2] != disparity.shape:
            raise DepthloopError(
                f"RGB {rgb.shape[1]}x{rgb.shape[0]} and disparity "
                f"{disparity.shape[1]}x{disparity.shape[0]} differ in size"
            )
        rgb = rgb if self.needs_rgb else None
        return FilledFrame(fill_native(self.loaded, disparity, rgb, self.device, self.resize))


def device_for(name: str) -> torch.device:
    """The torch device called ``name``: ``auto`` (CUDA when present), ``cpu`` or ``cuda``."""
    if name == "cuda" and not torch.cuda.is_available():
        raise DepthloopError("device cuda: no CUDA device is available; use cpu")
    return pick_device(name)


def load_filler(path: str | Path, device: str = "auto", resize: str = "nearest") -> Filler:
    """The filler a checkpoint holds: the paper's completion network or its loop model."""
    if resize not in ("nearest", "linear"):
        raise file_error(path, f"resize must be 'nearest' or 'linear', found {resize!r}")
    return Filler(load_any_checkpoint(path, FILLER_KINDS), device_for(device), resize)
