"""Network inputs and targets, read from disk one frame at a time (nothing held in memory)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from depthloop.data.hiding import hide_donor_holes
from depthloop.errors import file_error
from depthloop.io.cityscapes import Frame, decode_disparity, frame_path, read_disparity, read_rgb
from depthloop.network.encodings import completion_input, rgb_input

# one frame as a dataset yields it: named tensors, and the frame's position under "index"
Item = dict[str, torch.Tensor | int]


class FrameDataset(Dataset):
    """Frames of a prepared tree as (input, target / scale, target validity) tensors.

    ``model_input`` is ``rgb`` (the loop's monocular U-Net) or ``completion`` (generation 0
    and its mask, plus RGB when ``use_rgb``). ``target_root`` holds the generation to learn;
    without it the dataset yields inputs only (prediction).

    With ``hide_offset`` > 0 (self-supervised completion), frame i's measured map also loses
    the pixels that are holes in frame i + hide_offset (a real hole shape), and ``valid``
    marks exactly those hidden pixels: the loss learns measurements the input did not see.
    """

    def __init__(
        self,
        frames: list[Frame],
        prepared_root: str | Path,
        *,
        model_input: str,
        target_scale: float,
        target_root: str | Path | None = None,
        measured_root: str | Path | None = None,
        use_rgb: bool = False,
        hide_offset: int = 0,
    ) -> None:
        if model_input not in ("rgb", "completion"):
            raise ValueError(f"model_input must be 'rgb' or 'completion', got {model_input!r}")
        if model_input == "completion" and measured_root is None:
            raise ValueError("the completion input needs measured_root (generation 0)")
        self.frames = list(frames)
        self.prepared_root = Path(prepared_root)
        self.model_input = model_input
        self.target_scale = float(target_scale)
        self.target_root = None if target_root is None else Path(target_root)
        self.measured_root = None if measured_root is None else Path(measured_root)
        self.use_rgb = use_rgb
        self.hide_offset = hide_offset

    def _measured_root(self) -> Path:
        """The measured tree of the completion input (``__init__`` refuses it missing)."""
        assert self.measured_root is not None, "the completion input reads measured_root"
        return self.measured_root

    def __len__(self) -> int:
        return len(self.frames)

    def measured_codes(self, index: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Generation 0 of a frame as the network sees it, and the pixels hidden from it."""
        measured_root = self._measured_root()
        codes = read_disparity(frame_path(measured_root, "disparity", self.frames[index]))
        if not self.hide_offset:
            return codes, None
        donor = self.frames[(index + self.hide_offset) % len(self.frames)]
        reduced = hide_donor_holes(
            codes, read_disparity(frame_path(measured_root, "disparity", donor))
        )
        return reduced, (codes > 0) & (reduced == 0)

    def read_input(self, index: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Network input of a frame, and the measured pixels hidden from it (or None)."""
        frame = self.frames[index]
        rgb_path = frame_path(self.prepared_root, "leftImg8bit", frame)
        if self.model_input == "rgb":
            return rgb_input(read_rgb(rgb_path)), None
        rgb = read_rgb(rgb_path) if self.use_rgb else None
        codes, hidden = self.measured_codes(index)
        if rgb is not None and rgb.shape[:2] != codes.shape:
            raise file_error(
                frame_path(self._measured_root(), "disparity", frame),
                f"size {codes.shape[1]}x{codes.shape[0]} does not match its RGB image "
                f"({rgb.shape[1]}x{rgb.shape[0]})",
            )
        return completion_input(codes, self.target_scale, rgb), hidden

    def __getitem__(self, index: int) -> Item:
        x, hidden = self.read_input(index)
        network_input = torch.from_numpy(x)
        item: Item = {"x": network_input, "index": index}
        if self.target_root is not None:
            path = frame_path(self.target_root, "disparity", self.frames[index])
            disparity, valid = decode_disparity(read_disparity(path))
            if disparity.shape != tuple(network_input.shape[1:]):
                raise file_error(
                    path,
                    f"size {disparity.shape[1]}x{disparity.shape[0]} does not match the input "
                    f"({network_input.shape[2]}x{network_input.shape[1]})",
                )
            item["y"] = torch.from_numpy(disparity / np.float32(self.target_scale))[None]
            loss_mask = valid if hidden is None else hidden
            item["valid"] = torch.from_numpy(loss_mask)[None]
        return item
