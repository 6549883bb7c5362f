"""Training frames of the guided filler: its input, what it learns, and where.

Two supervisions (``supervision``):

- ``ground_truth``: the input is generation 0; the target is the exact disparity of the
  embedded data on the hole pixels (``disparity_gt/`` of the prepared tree).
- ``hidden_measurements``: self-supervised, for data without ground truth (Cityscapes). Measured
  pixels are hidden under hole shapes drawn like real holes (``hide_like_holes``): another
  frame's holes, shifted; the frame's own holes grown sideways, as occlusion and textureless
  borders grow; and, for some frames, a fresh left-border band. The target is the hidden
  measurement; the true holes are left to the photometric term, which compares the left view
  with the right view warped by the fill (``rightImg8bit/`` of the prepared tree).

Hiding draws from torch's random stream, so a run is repeatable for a given seed and number
of loader workers; validation frames hide the same pixels every epoch (seeded by index).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from depthloop.data.dataset import Item
from depthloop.errors import file_error
from depthloop.io.cityscapes import Frame, decode_disparity, frame_path, read_disparity, read_rgb
from depthloop.network.encodings import rgb_input
from depthloop.network.guided_encoding import guided_input

GROUND_TRUTH, HIDDEN_MEASUREMENTS = "ground_truth", "hidden_measurements"
SUPERVISIONS = (GROUND_TRUTH, HIDDEN_MEASUREMENTS)
# hole shapes for the hidden-measurement supervision
MAX_DONOR_SHIFT_FRACTION = 0.25  # a donor's holes move right by up to a quarter of the width
MAX_DONOR_SHIFT_ROWS = 8  # ... and up or down by up to 8 rows
MAX_GROW_LEFT_PX = 9  # own holes grow left (occlusions lie left of foreground edges) ...
MAX_GROW_RIGHT_PX = 4  # ... and a little right
BORDER_BAND_PROBABILITY = 0.3  # share of frames that also get a fresh left-border band
BORDER_BAND_PX = (12, 40)  # its width range at 240 px: SGBM's left band is max_disparity wide
BORDER_BAND_WIDTH_PX = 240  # ... scaled with the frame's width
BORDER_COLUMN_VALID = 0.5  # the frame's own left band ends at the first column half measured
MIN_KEPT_FRACTION = 0.25  # a hole shape is added only while this share of measurements stays


def grow_sideways(holes: np.ndarray, left: int, right: int) -> np.ndarray:
    """``holes`` dilated by ``left`` pixels to the left and ``right`` pixels to the right."""
    grown = holes.copy()
    for step in range(1, left + 1):
        grown[:, :-step] |= holes[:, step:]
    for step in range(1, right + 1):
        grown[:, step:] |= holes[:, :-step]
    return grown


def hide_like_holes(
    valid: np.ndarray, donor_valid: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The measured pixels of ``valid`` to hide, in shapes like real stereo holes.

    Another frame's holes, moved; then the frame's own holes grown sideways and a left-border
    band, each only while at least MIN_KEPT_FRACTION of the measured pixels stays visible.
    """
    height, width = valid.shape
    shift_x = int(rng.integers(0, max(1, int(width * MAX_DONOR_SHIFT_FRACTION))))
    shift_y = int(rng.integers(-MAX_DONOR_SHIFT_ROWS, MAX_DONOR_SHIFT_ROWS + 1))
    left = int(rng.integers(1, MAX_GROW_LEFT_PX + 1))
    right = int(rng.integers(0, MAX_GROW_RIGHT_PX + 1))
    band = int(rng.integers(*BORDER_BAND_PX) * width / BORDER_BAND_WIDTH_PX)
    with_band = rng.random() < BORDER_BAND_PROBABILITY
    kept_enough = lambda hide: (valid & ~hide).sum() >= MIN_KEPT_FRACTION * valid.sum()  # noqa: E731
    # another frame's holes, moved so its left band and occlusions land on measured pixels
    hide = np.roll(~donor_valid, (shift_y, shift_x), axis=(0, 1))
    if not kept_enough(hide):
        return np.zeros_like(valid)
    # the frame's own holes grown sideways: the borders the matcher nearly gave up on
    extras = [grow_sideways(~valid, left, right)]
    if with_band:
        # a band just right of the frame's own left-border band: measured pixels with nothing
        # measured to their left, as the border band's holes are
        border = int(np.argmax(valid.mean(axis=0) > BORDER_COLUMN_VALID))
        extras.append(np.broadcast_to(np.arange(width) < border + band, valid.shape))
    for extra in extras:
        if kept_enough(hide | extra):
            hide = hide | extra
    return valid & hide


class GuidedDataset(Dataset):
    """Frames of a prepared tree as guided-filler tensors.

    Each item holds ``x`` (8, H, W), ``y`` (target / frame unit), ``valid`` (where the loss
    looks), ``scale`` (the frame unit, px), and for ``hidden_measurements`` the photometric
    term's ``holes`` (true holes of the input), ``left`` and ``right`` (RGB in [0, 1]).
    """

    def __init__(
        self,
        frames: list[Frame],
        prepared_root: str | Path,
        *,
        measured_root: str | Path,
        supervision: str,
        fixed_hiding: bool = False,
        seed: int = 0,
        target_scale: float = 1.0,
        target_root: str | Path | None = None,
    ) -> None:
        if supervision not in SUPERVISIONS:
            raise ValueError(f"supervision must be one of {SUPERVISIONS}, got {supervision!r}")
        self.frames = list(frames)
        self.prepared_root = Path(prepared_root)
        self.measured_root = Path(measured_root)
        self.supervision = supervision
        self.fixed_hiding = fixed_hiding
        self.seed = seed

    def __len__(self) -> int:
        return len(self.frames)

    def _measured(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        path = frame_path(self.measured_root, "disparity", self.frames[index])
        return decode_disparity(read_disparity(path))

    def _rng(self, index: int) -> np.random.Generator:
        if self.fixed_hiding:
            return np.random.default_rng([self.seed, index])
        # torch's stream: seeded by torch.manual_seed in this process and in each loader worker
        return np.random.default_rng(int(torch.randint(2**31 - 1, ()).item()))

    def __getitem__(self, index: int) -> Item:
        frame = self.frames[index]
        rgb_path = frame_path(self.prepared_root, "leftImg8bit", frame)
        rgb = read_rgb(rgb_path)
        disparity, valid = self._measured(index)
        if rgb.shape[:2] != disparity.shape:
            raise file_error(rgb_path, f"size does not match {frame.stem}'s disparity map")
        if self.supervision == GROUND_TRUTH:
            target, target_valid = decode_disparity(
                read_disparity(frame_path(self.prepared_root, "disparity_gt", frame))
            )
            seen, supervised = valid, ~valid & target_valid
        else:
            rng = self._rng(index)
            donor = (index + 1 + int(rng.integers(0, len(self.frames) - 1))) % len(self.frames)
            hidden = hide_like_holes(valid, self._measured(donor)[1], rng)
            target, seen, supervised = disparity, valid & ~hidden, hidden
        x, scale = guided_input(np.where(seen, disparity, np.float32(0)), seen, rgb)
        item: Item = {
            "x": torch.from_numpy(x),
            "y": torch.from_numpy(target / np.float32(scale))[None],
            "valid": torch.from_numpy(supervised)[None],
            "scale": torch.tensor([[[scale]]], dtype=torch.float32),
            "index": index,
        }
        if self.supervision == HIDDEN_MEASUREMENTS:
            right_path = frame_path(self.prepared_root, "rightImg8bit", frame)
            if not right_path.is_file():
                raise file_error(
                    right_path,
                    "missing: the hidden_measurements supervision reads the right view "
                    "(rightImg8bit/ in the source tree; prepare copies it)",
                )
            item["holes"] = torch.from_numpy(~valid)[None]
            item["left"] = torch.from_numpy(rgb_input(rgb))
            item["right"] = torch.from_numpy(rgb_input(read_rgb(right_path)))
        return item
