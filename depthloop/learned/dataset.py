"""Training frames of the guided filler: its input, what it learns, and where.

Two supervisions (``supervision``):

- ``ground_truth``: the input is generation 0; the target is the exact disparity of the
  embedded data on the hole pixels (``disparity_gt/`` of the prepared tree).
- ``hidden_measurements``: self-supervised, for data without ground truth (Cityscapes, or any
  stereo tree of one's own). Measured pixels are hidden and become the target. The
  ``kinds`` hiding (the default, ``hide_like_kinds``) hides them in the kinds and shares of the
  frame's own holes (``depthloop.stereo.holes.kind_map``); the ``donor`` hiding
  (``hide_like_holes``, the first protocol) under another frame's holes, shifted, the frame's
  own holes grown sideways, and for some frames a fresh left-border band. The photometric term
  compares the left view with the right view warped by the fill on the true holes (and, with
  ``kinds``, on the hidden pixels too), where the right camera sees them (``rightImg8bit/``;
  ``right_views=False`` for a tree without them).

With ``crop`` each item is a random (width, height) window of the frame, encoded on the whole
frame first; ``repeats`` lists every frame that many times (fresh hidings and crops each time),
so an epoch of a tree of two frames still holds many batches.

Hiding draws from torch's random stream, so a run is repeatable for a given seed and number
of loader workers; validation frames hide the same pixels every epoch (seeded by index).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from depthloop.data.dataset import Item
from depthloop.data.hiding import (
    hide_like_holes,
    hide_like_kinds,
)
from depthloop.errors import file_error
from depthloop.io.cityscapes import Frame, decode_disparity, frame_path, read_disparity, read_rgb
from depthloop.learned.encoding import guided_input
from depthloop.network.encodings import rgb_input

GROUND_TRUTH, HIDDEN_MEASUREMENTS = "ground_truth", "hidden_measurements"

SUPERVISIONS = (GROUND_TRUTH, HIDDEN_MEASUREMENTS)

# (disparity, valid, left, right) -> (disparity, valid): the map as a filler sees it at work,
# e.g. depthloop.fill.stereo.remeasure_band (a layer above this one, so it is passed in)
Remeasure = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]
]

# how hidden_measurements hides: in the frame's own kinds of hole (hide_like_kinds), or under
# another frame's holes moved and its own grown (hide_like_holes, the first protocol)
KIND_HIDING, DONOR_HIDING = "kinds", "donor"

HIDINGS = (KIND_HIDING, DONOR_HIDING)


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
        hiding: str = KIND_HIDING,
        crop: tuple[int, int] | None = None,
        right_views: bool = True,
        repeats: int = 1,
        crops_per_item: int = 1,
        remeasure: Remeasure | None = None,
    ) -> None:
        if supervision not in SUPERVISIONS:
            raise ValueError(f"supervision must be one of {SUPERVISIONS}, got {supervision!r}")
        if hiding not in HIDINGS:
            raise ValueError(f"hiding must be one of {HIDINGS}, got {hiding!r}")
        self.frames = list(frames)
        self.prepared_root = Path(prepared_root)
        self.measured_root = Path(measured_root)
        self.supervision = supervision
        self.fixed_hiding = fixed_hiding
        self.seed = seed
        self.hiding = hiding
        self.crop = crop
        self.right_views = right_views
        self.repeats = repeats
        self.crops_per_item = crops_per_item if crop is not None else 1
        self.remeasure = remeasure

    def __len__(self) -> int:
        return len(self.frames) * self.repeats

    def _measured(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        path = frame_path(self.measured_root, "disparity", self.frames[index])
        return decode_disparity(read_disparity(path))

    def _rng(self, index: int) -> np.random.Generator:
        if self.fixed_hiding:
            return np.random.default_rng([self.seed, index])
        # torch's stream: seeded by torch.manual_seed in this process and in each loader worker
        return np.random.default_rng(int(torch.randint(2**31 - 1, ()).item()))

    def __getitem__(self, index: int) -> Item:
        # ground truth without crops draws nothing: its runs stay as they were
        drawn = self.supervision == HIDDEN_MEASUREMENTS or self.crop is not None
        rng = self._rng(index) if drawn else None
        index = index % len(self.frames)
        item = self._frame_item(index, rng)
        if rng is None or self.crop is None:
            return item
        if self.crops_per_item == 1:
            return cropped(item, self.crop, rng)
        # several crops of one hiding: the frame's encoding is the costly part, paid once
        crops = [cropped(item, self.crop, rng) for _ in range(self.crops_per_item)]
        stacked: Item = {}
        for name, value in crops[0].items():
            pieces = [c[name] for c in crops]
            tensors = [piece for piece in pieces if isinstance(piece, torch.Tensor)]
            stacked[name] = torch.stack(tensors) if len(tensors) == len(pieces) else value
        return stacked

    def collate(self, items: list[Item]) -> dict[str, torch.Tensor]:
        """A batch of items; with ``crops_per_item`` > 1 each item's crops become samples."""
        batch = default_collate(items)
        if self.crops_per_item == 1:
            return batch
        return {
            name: value.flatten(0, 1)
            if name != "index"
            else value.repeat_interleave(self.crops_per_item)
            for name, value in batch.items()
        }

    def _frame_item(self, index: int, rng: np.random.Generator | None) -> Item:
        frame = self.frames[index]
        rgb_path = frame_path(self.prepared_root, "leftImg8bit", frame)
        rgb = read_rgb(rgb_path)
        disparity, valid = self._measured(index)
        if rgb.shape[:2] != disparity.shape:
            raise file_error(rgb_path, f"size does not match {frame.stem}'s disparity map")
        right = None
        if self.supervision == HIDDEN_MEASUREMENTS and self.right_views:
            right_path = frame_path(self.prepared_root, "rightImg8bit", frame)
            if not right_path.is_file():
                raise file_error(
                    right_path,
                    "missing: the hidden_measurements supervision reads the right view "
                    "(rightImg8bit/ in the source tree; prepare copies it)",
                )
            right = read_rgb(right_path)
            if self.remeasure is not None:
                # what the filler sees at work: the band matched again from the right view
                disparity, valid = self.remeasure(disparity, valid, rgb, right)
        if self.supervision == GROUND_TRUTH:
            target, target_valid = decode_disparity(
                read_disparity(frame_path(self.prepared_root, "disparity_gt", frame))
            )
            seen, supervised = valid, ~valid & target_valid
        else:
            assert rng is not None  # drawn for every hidden_measurements item
            if self.hiding == KIND_HIDING:
                hidden = hide_like_kinds(disparity, valid, rgb, rng)
            else:
                others = max(len(self.frames) - 1, 1)
                donor = (index + 1 + int(rng.integers(0, others))) % len(self.frames)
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
        if right is not None:
            # the photometric term's pixels: the true holes, and with the kinds hiding the
            # hidden pixels too, where the right view sees them (photometric_error leaves out
            # what the fill says the right camera cannot see: the left-right check)
            photometric = ~seen if self.hiding == KIND_HIDING else ~valid
            item["holes"] = torch.from_numpy(photometric)[None]
            item["left"] = torch.from_numpy(rgb_input(rgb))
            item["right"] = torch.from_numpy(rgb_input(right))
        return item


def cropped(item: Item, size: tuple[int, int], rng: np.random.Generator) -> Item:
    """``item``'s image tensors cut to ``size`` (width, height) at a random place, a frame
    smaller than that padded with zeros (nothing supervised, no hole, no view there). The
    input is encoded on the whole frame first, so a crop sees what the full frame's
    fill sees."""
    width, height = size
    frame_height, frame_width = item["x"].shape[1:]  # type: ignore[union-attr]
    top = int(rng.integers(0, max(frame_height - height, 0) + 1))
    left = int(rng.integers(0, max(frame_width - width, 0) + 1))
    out: Item = {}
    for name, value in item.items():
        if not isinstance(value, torch.Tensor) or value.shape[1:] != (frame_height, frame_width):
            out[name] = value  # the frame unit, the index
            continue
        piece = value[:, top : top + height, left : left + width]
        pad = (0, width - piece.shape[2], 0, height - piece.shape[1])
        out[name] = torch.nn.functional.pad(piece, pad) if any(pad) else piece.contiguous()
    return out
