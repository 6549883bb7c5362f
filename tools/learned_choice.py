"""A learned choice among the surfaces a hole could take, from their match in the right view.

``python -m tools.learned_choice [--train-frames N] [--steps N] [--other-kinds-only]``

The default's ``nearby_surface_at_holes`` is a hand rule: at holes of the other kinds it takes
the deepest measurement within 20 px or the nearest within 5 px where its right-view patch
costs less than a 1.5th of the background value's. This tool asks whether a small network
that learns the choice does better, and on which frames. At every hole with a measurement
either side on its row (not the band) it offers ``CANDIDATES`` (the background value, the
left and right neighbours, the row interpolation, the deepest and nearest measurement within
5 and 20 px), each with its ``depthloop.fill.stereo.photometric_cost``; an MLP shared by the
candidates scores each from its cost (absolute and over the cheapest), its offset from the
background value over the row's gap, and the pixel's kind, gap, run length and grey gradient,
and is trained to minimise the expected |error| over the gap of its softmax choice.

It is trained either on the street renders' train frames with their ground truth, or on a
scored tree's own measured pixels hidden in its own kinds of hole (``hide_like_kinds``, never
its ground truth), and it fills the holes it chooses at; every other hole keeps the default's
value. Printed: hole MAE px over all holes, the default against the learned choice, on the
real frames (per matcher), the test split and the shifted camera, with the oracle of the
candidates (the best of them at each pixel, a bound on any choice among them).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from depthloop.classical import fill_background, hole_runs, runs_interpolation
from depthloop.data.guided_dataset import hide_like_kinds
from depthloop.fill.stereo import (
    complete_stereo_background,
    deepest_nearby,
    nearest_nearby,
    photometric_cost,
    remeasure_band,
)
from depthloop.io.cityscapes import (
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.stereo.holes import (
    OCCLUSION,
    OTHER,
    TEXTURELESS,
    grey_gradient_at,
    grey_image,
    kinds_at_holes,
)

# name -> (tree with the views and ground truth, tree with the measured maps, split)
SETS = {
    "street train": ("data/prepared", "data/gen_0", "train"),
    "real": ("data/real", "data/real", "test"),
    "test split": ("data/prepared", "data/gen_0", "test"),
    "shifted camera": ("data/shifted", "data/shifted", "test"),
    "randomised": ("data/randomised", "data/randomised", "val"),
}
CANDIDATES = (
    "background",
    "left neighbour",
    "right neighbour",
    "row interpolation",
    "deepest within 20 px",
    "nearest within 5 px",
    "deepest within 5 px",
    "nearest within 20 px",
)
CANDIDATE_FEATURES = 5
PIXEL_FEATURES = 6
HIDDEN_UNITS = 32
BATCH_PIXELS = 4096
HIDINGS_PER_FRAME = 2


@dataclass
class Holes:
    """The holes one frame's choice is made at, with their candidates and features."""

    values: np.ndarray  # float32 (N, candidates) px; an unavailable one is the background's
    available: np.ndarray  # bool (N, candidates)
    candidate_features: np.ndarray  # float32 (N, candidates, CANDIDATE_FEATURES)
    pixel_features: np.ndarray  # float32 (N, PIXEL_FEATURES)
    gap: np.ndarray  # float32 (N,) px: between the row neighbours
    default: np.ndarray  # float32 (N,) px: the default fill's value
    target: np.ndarray  # float32 (N,) px: ground truth, or the hidden measurement
    scored: np.ndarray  # bool (N,): where the target holds
    group: str  # the frame's city: a matcher's group on the real frames
    rest_error: float = 0.0  # sum of the default's |error| at the frame's other holes
    rest_pixels: int = 0


def frame_holes(
    disparity: np.ndarray,
    valid: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    target: np.ndarray,
    scored: np.ndarray,
    group: str,
    kinds: tuple[int, ...],
) -> Holes:
    """``Holes`` of a map whose band ``remeasure_band`` matched again, against ``target`` at
    the ``scored`` pixels (bool: the map's holes before the band was matched again, where
    the target holds); the default's error at the scored pixels it leaves out (the band,
    one-sided runs, kinds not in ``kinds``) goes to ``rest_error``."""
    default = complete_stereo_background(disparity, valid, left, right)[0]
    holes = np.flatnonzero(~valid)
    length, before, after, _ = hole_runs(disparity, valid)
    left_side, right_side = np.repeat(before, length), np.repeat(after, length)
    hole_kind = kinds_at_holes(disparity, valid, left)
    used = np.isin(hole_kind, kinds) & ~np.isnan(left_side + right_side)
    columns = [
        fill_background(disparity, valid).ravel()[holes],
        left_side,
        right_side,
        runs_interpolation(length, before, after),
        deepest_nearby(disparity, valid, 20).ravel()[holes],
        nearest_nearby(disparity, valid, 5).ravel()[holes],
        deepest_nearby(disparity, valid, 5).ravel()[holes],
        nearest_nearby(disparity, valid, 20).ravel()[holes],
    ]
    values = np.stack(columns, 1)[used].astype(np.float32)
    available = np.isfinite(values)
    values = np.where(available, values, values[:, :1])
    pixels = holes[used]
    cost = np.log1p(np.stack([photometric_cost(left, right, pixels, c) for c in values.T], 1))
    gap = np.abs(left_side - right_side)[used].astype(np.float32)
    offset = values - values[:, :1]
    candidate_features = np.stack(
        [
            cost,
            cost - cost.min(axis=1, keepdims=True),
            offset / (gap[:, None] + 1),
            np.log1p(np.abs(offset)),
            available,
        ],
        2,
    )
    kind = hole_kind[used]
    pixel_features = np.stack(
        [
            kind == OCCLUSION,
            kind == TEXTURELESS,
            kind == OTHER,
            np.log1p(gap),
            np.log1p(np.repeat(length, length)[used]),
            np.log1p(grey_gradient_at(grey_image(left), pixels)),
        ],
        1,
    )
    rest = scored.copy()
    rest.ravel()[pixels] = False
    return Holes(
        values,
        available,
        candidate_features.astype(np.float32),
        pixel_features.astype(np.float32),
        gap,
        default.ravel()[pixels],
        target.ravel()[pixels],
        scored.ravel()[pixels],
        group,
        float(np.abs(default - target)[rest].sum()),
        int(rest.sum()),
    )


@dataclass
class TreeFrame:
    """One frame of a set: its measured map, views and ground truth."""

    disparity: np.ndarray
    valid: np.ndarray
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    truth_valid: np.ndarray
    city: str


def tree_frames(root: Path, name: str, count: int | None) -> Iterator[TreeFrame]:
    """The first ``count`` frames of a set (all with None) under ``root`` (the repository's)."""
    views, measured = (root / tree for tree in SETS[name][:2])
    for frame in read_frame_index(views / "frames.csv", [SETS[name][2]])[:count]:
        disparity, valid = decode_disparity(
            read_disparity(frame_path(measured, "disparity", frame))
        )
        truth, truth_valid = decode_disparity(
            read_disparity(frame_path(views, "disparity_gt", frame))
        )
        left = read_rgb(frame_path(views, "leftImg8bit", frame))
        right = read_rgb(frame_path(views, "rightImg8bit", frame))
        yield TreeFrame(disparity, valid, left, right, truth, truth_valid, frame.city)


def scored_holes(root: Path, name: str, count: int | None, kinds: tuple[int, ...]) -> list[Holes]:
    """``Holes`` of a set's frames, scored against their ground truth at every hole."""
    holes = []
    for f in tree_frames(root, name, count):
        remeasured = remeasure_band(f.disparity, f.valid, f.left, f.right)
        scored = ~f.valid & f.truth_valid
        holes.append(frame_holes(*remeasured, f.left, f.right, f.truth, scored, f.city, kinds))
    return holes


def hidden_holes(
    root: Path, name: str, count: int | None, kinds: tuple[int, ...], seed: int = 0
) -> list[Holes]:
    """``Holes`` of a set's measured pixels (the band matched again) hidden in its own kinds
    of hole, scored against their measurement; the ground truth is never read into them."""
    hidden = []
    for number, f in enumerate(tree_frames(root, name, count)):
        disparity, valid = remeasure_band(f.disparity, f.valid, f.left, f.right)
        for repeat in range(HIDINGS_PER_FRAME):
            rng = np.random.default_rng([seed, number, repeat])
            hide = hide_like_kinds(disparity, valid, f.left, rng)
            kept = valid & ~hide
            reduced = np.where(kept, disparity, np.float32(0))
            holes = frame_holes(reduced, kept, f.left, f.right, disparity, hide, f.city, kinds)
            hidden.append(holes)
    return hidden


class Chooser(torch.nn.Module):
    """Scores each candidate from its features and the pixel's; a softmax over the available."""

    def __init__(self) -> None:
        super().__init__()
        self.score = torch.nn.Sequential(
            torch.nn.Linear(CANDIDATE_FEATURES + PIXEL_FEATURES, HIDDEN_UNITS),
            torch.nn.ReLU(),
            torch.nn.Linear(HIDDEN_UNITS, HIDDEN_UNITS),
            torch.nn.ReLU(),
            torch.nn.Linear(HIDDEN_UNITS, 1),
        )

    def forward(
        self, candidate: torch.Tensor, pixel: torch.Tensor, available: torch.Tensor
    ) -> torch.Tensor:
        both = torch.cat([candidate, pixel[:, None].expand(-1, candidate.shape[1], -1)], 2)
        return self.score(both).squeeze(2).masked_fill(~available, -1e9)


def train_chooser(frames: list[Holes], steps: int, seed: int = 0) -> Chooser:
    """The chooser fitted to the scored holes of ``frames``: Adam on random batches."""
    torch.manual_seed(seed)

    def stacked(field: str) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([getattr(f, field)[f.scored] for f in frames]))

    candidate, pixel = stacked("candidate_features"), stacked("pixel_features")
    available = stacked("available")
    error = (stacked("values") - stacked("target")[:, None]).abs() / (stacked("gap")[:, None] + 1)
    chooser = Chooser()
    optimiser = torch.optim.Adam(chooser.parameters(), lr=3e-3)
    for _ in range(steps):
        batch = torch.randint(0, candidate.shape[0], (BATCH_PIXELS,))
        choice = torch.softmax(chooser(candidate[batch], pixel[batch], available[batch]), 1)
        loss = (choice * error[batch]).sum(1).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return chooser


def chosen(chooser: Chooser, holes: Holes) -> np.ndarray:
    """The chooser's candidate at each hole (px)."""
    with torch.no_grad():
        scores = chooser(
            torch.from_numpy(holes.candidate_features),
            torch.from_numpy(holes.pixel_features),
            torch.from_numpy(holes.available),
        )
    return holes.values[np.arange(len(holes.values)), scores.argmax(1).numpy()]


def scores(chooser: Chooser, frames: list[Holes]) -> dict[str, tuple[float, float, float]]:
    """(default, learned, oracle) hole MAE px over all holes, per group and ``pooled``."""
    sums: dict[str, np.ndarray] = {}
    for holes in frames:
        at = holes.scored
        errors = [
            np.abs(values - holes.target)[at].sum()
            for values in (holes.default, chosen(chooser, holes))
        ]
        errors.append(np.abs(holes.values - holes.target[:, None]).min(axis=1)[at].sum())
        row = np.array([*(e + holes.rest_error for e in errors), at.sum() + holes.rest_pixels])
        for group in (holes.group, "pooled"):
            sums[group] = sums.get(group, 0) + row
    return {group: tuple(row[:3] / row[3]) for group, row in sums.items()}


def report(label: str, chooser: Chooser, frames: list[Holes]) -> None:
    """One line per group: the default, the learned choice (and over the default), the oracle."""
    by_group = scores(chooser, frames)
    if len(by_group) == 2:  # one group: its rows are the pooled ones
        by_group = {"pooled": by_group["pooled"]}
    for group, (default, learned, oracle) in sorted(by_group.items()):
        print(
            f"| {label} | {group} | {default:.3f} | {learned:.3f} ({learned / default:.2f}x) "
            f"| {oracle:.3f} |",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=Path(), help="the root holding data/")
    parser.add_argument("--train-frames", type=int, default=60)
    parser.add_argument("--eval-frames", type=int, default=25)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument(
        "--other-kinds-only",
        action="store_true",
        help="choose at the holes of the other kinds only, as the default's rule does "
        "(default: occlusion-like, textureless and other holes)",
    )
    args = parser.parse_args()
    kinds = (OTHER,) if args.other_kinds_only else (OCCLUSION, TEXTURELESS, OTHER)
    start = time.perf_counter()
    evaluated = {
        name: scored_holes(args.data, name, args.eval_frames, kinds)
        for name in ("real", "test split", "shifted camera")
    }
    street = scored_holes(args.data, "street train", args.train_frames, kinds)
    on_renders = train_chooser(street, args.steps)
    print("| trained on | set | default | learned choice | oracle of the candidates |")
    print("|---|---|---|---|---|")
    for name, frames in evaluated.items():
        report(f"street renders, ground truth -> {name}", on_renders, frames)
    for name in ("real", "shifted camera"):
        own = train_chooser(hidden_holes(args.data, name, args.eval_frames, kinds), args.steps)
        report(f"{name}'s own hidden pixels -> {name}", own, evaluated[name])
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
