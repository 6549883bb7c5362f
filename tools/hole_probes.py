"""More sources of information at a tree's holes, each scored on every set.

``python -m tools.hole_probes [--frames N] [--probes NAME ...]``

Each probe asks whether something a user's tree holds (its views, its matcher, the fills
already made) tells the default's values or the self-supervision something new at the real
holes:

- ``coarse``: the pair matched again at half and quarter size by the project SGBM (larger
  windows in full-size pixels, which textureless surfaces need): at the holes left after the
  band's match where the coarse map measures, its value (nearest-upsampled) against the
  default's, by kind of hole.
- ``stricter``: the measured pixels a stricter project SGBM loses (uniqueness 25 % instead of
  15 %, speckle window 400 px instead of 60) as a hiding like the real holes: failures of the
  same matcher one notch milder. Hidden either as they are, or as the cells of
  ``HIDING_CELL_PX`` that hold most of them (as many pixels as ``hide_like_kinds`` hides),
  and filled by every classical fill. The hidden MAE against the true hole MAE over those
  methods (Spearman, median ratio), beside the same for the tree's own kinds
  (``hide_like_kinds``, as ``evaluate``'s protocol hides; there it is scored over the learned
  rows too).
- ``cross check``: the right view's own disparity map (the pair matched with the views
  swapped and mirrored); at each hole the candidate of ``tools.learned_choice`` whose match
  in the right view carries the same disparity (within 1 px) replaces the default's value
  where the default's does not. Hole MAE over all holes against the default's.
- ``slope``: at each hole run outside the band (and not taking another surface nearby), the
  background side's slope over the ``SLOPE_PX`` measured pixels beyond it (steps of at most
  1 px) carried into the run, in place of the background's constant value.
- ``blend``: the default's and the guided filler's values mixed at each hole (a fixed weight,
  or by their confidences), with the per-pixel oracle of the two: whether their errors differ
  enough that a mix beats the default where a gate cannot (``models/guided/gt.pt`` and the
  adapted ones, the confidence at each tree's level).

Nothing here reads a scored frame's ground truth except to score.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from scipy.stats import spearmanr

from depthloop.classical import hole_runs
from depthloop.data.guided_dataset import (
    MAX_HIDDEN_OF_MEASURED,
    MIN_HIDDEN_OF_MEASURED,
    cells,
    hide_like_kinds,
)
from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.filler import (
    BASELINES,
    GUIDED_BASELINES,
    FilledFrame,
    classical_fill,
    classical_filler,
    network_filler,
)
from depthloop.fill.level import sampled, tree_level
from depthloop.fill.stereo import (
    MATCH_BLOCK_SIZE,
    STEREO_FILLS,
    complete_stereo_background,
    fill_stereo_background,
    remeasure_band,
    search_range,
)
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from depthloop.network.guided_encoding import scale_from_confidence
from depthloop.stereo import matcher
from depthloop.stereo.holes import HOLE_KINDS, OCCLUSION, OTHER, TEXTURELESS, kinds_at_holes
from tools.learned_choice import TreeFrame, frame_holes, tree_frames

SETS = ("real", "test split", "shifted camera", "randomised")
COARSE_FACTORS = (2, 4)
KIND_SEED = 7  # the hiding in the tree's own kinds, the reference row of ``stricter``
STRICTER = {"uniqueness": 25, "speckle_window": 400}
CROSS_CHECK_PX = 1.0
SLOPE_PX = 8
BLEND_WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)  # the guided value's weight
BLEND_MODELS = (
    ("real", "guided/gt.pt"),
    ("real", "adapted/real.pt"),
    ("test split", "guided/gt.pt"),
    ("shifted camera", "guided/gt.pt"),
    ("shifted camera", "adapted/shifted.pt"),
)
DEFAULT = "stereo_background"
PROBES = ("coarse", "stricter", "cross check", "slope", "blend")
KIND_SETS = {"other": (OTHER,), "all but the band": (OCCLUSION, TEXTURELESS, OTHER)}
METHODS = (*BASELINES, *GUIDED_BASELINES, *STEREO_FILLS)


def sgbm(
    left: np.ndarray, right: np.ndarray, search: int, uniqueness: int, speckle_window: int
) -> tuple[np.ndarray, np.ndarray]:
    """The project SGBM (``depthloop.stereo.matcher``) with its uniqueness and speckle window
    set, without its texture test (the tree's holes hold those failures already): (disparity
    float32 px, bool valid)."""
    mode = cv2.STEREO_SGBM_MODE_SGBM
    disparity = matcher.sgbm_disparity(
        left, right, search, MATCH_BLOCK_SIZE, mode, uniqueness, speckle_window
    )
    valid = disparity >= matcher.MIN_MEASURED_DISPARITY_PX
    return np.where(valid, disparity, np.float32(0)), valid


def coarse(frames: list[TreeFrame]) -> None:
    """Print the ``coarse`` probe's rows for one set."""
    sums: dict[tuple[int, str], np.ndarray] = {}
    for f in frames:
        height, width = f.valid.shape
        default = fill_stereo_background(f.disparity, f.valid, f.left, f.right)
        remeasured = remeasure_band(f.disparity, f.valid, f.left, f.right)[1]
        scored = ~remeasured & f.truth_valid
        kinds = np.zeros(f.valid.shape, np.int8)
        kinds.ravel()[np.flatnonzero(~f.valid)] = kinds_at_holes(f.disparity, f.valid, f.left)
        for factor in COARSE_FACTORS:
            size = (width // factor, height // factor)
            search = search_range(f.disparity / factor, f.valid)
            if size[0] - search <= MATCH_BLOCK_SIZE // 2:
                continue  # too narrow for SGBM at this size: the factor measures nothing
            left, right = (
                cv2.resize(view, size, interpolation=cv2.INTER_AREA) for view in (f.left, f.right)
            )
            small, small_valid = matcher.measure_disparity(left, right, search, MATCH_BLOCK_SIZE)
            value = cv2.resize(small * factor, (width, height), interpolation=cv2.INTER_NEAREST)
            measured = cv2.resize(
                small_valid.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST
            ).astype(bool)
            for code, kind in HOLE_KINDS.items():
                at = scored & (kinds == code)
                both = at & measured
                row = np.array(
                    [
                        at.sum(),
                        both.sum(),
                        np.abs(default - f.truth)[both].sum(),
                        np.abs(value - f.truth)[both].sum(),
                    ]
                )
                sums[(factor, kind)] = sums.get((factor, kind), 0) + row
    for (factor, kind), (holes, covered, default_error, coarse_error) in sums.items():
        pixels = max(covered, 1)
        print(
            f"| 1/{factor} | {kind} | {100 * covered / max(holes, 1):.0f} % | "
            f"{default_error / pixels:.2f} | {coarse_error / pixels:.2f} |"
        )


def densest_cells(valid: np.ndarray, lost: np.ndarray) -> np.ndarray:
    """The measured pixels of the ``HIDING_CELL_PX`` cells with the largest share of ``lost``
    pixels, as many as ``hide_like_kinds`` would hide (the holes' count, between its bounds)."""
    grid = cells(valid.shape).ravel()
    measured = np.bincount(grid, valid.ravel())
    share = np.bincount(grid, lost.ravel(), minlength=measured.size) / np.maximum(measured, 1)
    budget = np.clip(
        (~valid).sum(), MIN_HIDDEN_OF_MEASURED * valid.sum(), MAX_HIDDEN_OF_MEASURED * valid.sum()
    )
    order = np.argsort(-share, kind="stable")
    chosen = np.zeros(measured.size, bool)
    chosen[order[np.cumsum(measured[order]) - measured[order] < budget]] = True
    return valid & chosen[grid].reshape(valid.shape)


def stricter(frames: list[TreeFrame]) -> list[str]:
    """The ``stricter`` probe's rows for one set: one per hiding."""
    names = ("the tree's own kinds (hide_like_kinds)", "its failures", "the cells densest in them")
    true = np.zeros((len(METHODS), 2))
    hidden = {name: np.zeros((len(METHODS), 2)) for name in names}
    shares: dict[str, list[float]] = {name: [] for name in names}
    for number, f in enumerate(frames):
        search = search_range(f.disparity, f.valid)
        lost = f.valid & ~sgbm(f.left, f.right, search, **STRICTER)[1]
        rng = np.random.default_rng([KIND_SEED, number])
        kinds = hide_like_kinds(f.disparity, f.valid, f.left, rng)
        holes = ~f.valid & f.truth_valid
        for row, method in enumerate(METHODS):
            full = classical_fill(method, f.disparity, f.valid, f.left, f.right)
            true[row] += np.abs(full - f.truth)[holes].sum(), holes.sum()
        for name, hide in zip(names, (kinds, lost, densest_cells(f.valid, lost)), strict=True):
            kept = f.valid & ~hide
            if not kept.any():
                continue  # nothing left to fill from: the frame adds nothing to this hiding
            shares[name].append(hide.sum() / f.valid.sum())
            reduced = np.where(kept, f.disparity, np.float32(0))
            for row, method in enumerate(METHODS):
                less = classical_fill(method, reduced, kept, f.left, f.right)
                hidden[name][row] += np.abs(less - f.disparity)[hide].sum(), hide.sum()
    true_mae = true[:, 0] / true[:, 1]
    rows = []
    for name, sums in hidden.items():
        hidden_mae = sums[:, 0] / np.maximum(sums[:, 1], 1)
        rho = spearmanr(hidden_mae, true_mae).statistic
        rows.append(
            f"{name} | {100 * np.mean(shares[name]):.1f} % | {rho:.2f} | "
            f"{np.median(hidden_mae / true_mae):.2f} | {hidden_mae[-1]:.2f} / {true_mae[-1]:.2f}"
        )
    return rows


def right_map(f: TreeFrame) -> tuple[np.ndarray, np.ndarray]:
    """The right view's disparity map (px, valid): the pair swapped and mirrored."""
    search = search_range(f.disparity, f.valid)
    views = f.right[:, ::-1].copy(), f.left[:, ::-1].copy()
    mirrored = matcher.measure_disparity(*views, search, MATCH_BLOCK_SIZE)
    return mirrored[0][:, ::-1], mirrored[1][:, ::-1]


def agreement(
    values: np.ndarray,
    rows: np.ndarray,
    columns: np.ndarray,
    disparity_r: np.ndarray,
    valid_r: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(agrees, |right map - value|) of candidate values (N, C) px at the pixels (``rows``,
    ``columns``: N each): the right map measures their match within ``CROSS_CHECK_PX``."""
    width = valid_r.shape[1]
    match = np.rint(columns[:, None] - values).astype(np.int64)
    inside = (match >= 0) & (match < width)
    at = rows[:, None], np.clip(match, 0, width - 1)
    miss = np.abs(disparity_r[at] - values)
    return inside & valid_r[at] & (miss <= CROSS_CHECK_PX), miss


def cross_check(frames: list[TreeFrame], kinds: tuple[int, ...]) -> str:
    """The ``cross check`` probe's row for one set at the holes of ``kinds``."""
    default_sum = chosen_sum = pixels = changed = 0.0
    for f in frames:
        width = f.valid.shape[1]
        disparity_r, valid_r = right_map(f)
        disparity, valid = remeasure_band(f.disparity, f.valid, f.left, f.right)
        holes = frame_holes(
            disparity, valid, f.left, f.right, f.truth, ~f.valid & f.truth_valid, "", kinds
        )
        # the pixels frame_holes chose at, by its own rule
        length, before, after, _ = hole_runs(disparity, valid)
        sides = np.repeat(before, length) + np.repeat(after, length)
        used = np.isin(kinds_at_holes(disparity, valid, f.left), kinds) & ~np.isnan(sides)
        rows, columns = np.divmod(np.flatnonzero(~valid)[used], width)

        candidates, miss = agreement(holes.values, rows, columns, disparity_r, valid_r)
        candidates &= holes.available
        default = holes.default[:, None]
        default_agrees = agreement(default, rows, columns, disparity_r, valid_r)[0][:, 0]
        best = np.argmin(np.where(candidates, miss, np.inf), axis=1)
        take = candidates.any(axis=1) & ~default_agrees
        value = np.where(take, holes.values[np.arange(len(best)), best], holes.default)
        at = holes.scored
        default_sum += np.abs(holes.default - holes.target)[at].sum() + holes.rest_error
        chosen_sum += np.abs(value - holes.target)[at].sum() + holes.rest_error
        pixels += at.sum() + holes.rest_pixels
        changed += (take & at).sum()
    return (
        f"{100 * changed / pixels:.1f} % | {default_sum / pixels:.3f} | {chosen_sum / pixels:.3f} "
        f"({chosen_sum / default_sum:.3f}x)"
    )


def slope_fill(f: TreeFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(default, with the background side's slope, hole kinds, where the slope was carried)
    at the holes (raster order) of the map whose band was matched again."""
    disparity, valid = remeasure_band(f.disparity, f.valid, f.left, f.right)
    default, took = complete_stereo_background(disparity, valid, f.left, f.right)
    width = valid.shape[1]
    length, before, after, _ = hole_runs(disparity, valid)
    holes = np.flatnonzero(~valid)
    starts = np.cumsum(length) - length
    rows, first = np.divmod(holes[starts], width)
    # the background side: the farther (smaller) of the two, or the only one
    left_side = np.isnan(after) | (before <= after)
    near = np.where(left_side, first - 1, first + length)  # its measured pixel by the run
    away = np.where(left_side, -1, 1)[:, None] * np.arange(SLOPE_PX + 1)[None]
    columns = near[:, None] + away
    inside = (columns >= 0) & (columns < width)
    at = rows[:, None], np.clip(columns, 0, width - 1)
    values = disparity[at]
    smooth = (valid[at] & inside).all(axis=1) & (np.abs(np.diff(values, axis=1)) <= 1).all(axis=1)
    slope = np.where(smooth, (values[:, 0] - values[:, SLOPE_PX]) / SLOPE_PX, 0)
    offset = np.arange(holes.size) - np.repeat(starts, length)  # from the run's first pixel
    left_hole = np.repeat(left_side, length)
    steps = np.where(left_hole, offset + 1, np.repeat(length, length) - offset)
    base = np.repeat(np.where(left_side, before, after), length)
    front = np.repeat(np.where(left_side, after, before), length)
    carried = base + np.repeat(slope, length) * steps
    carried = np.maximum(np.fmin(carried, front), matcher.MIN_MEASURED_DISPARITY_PX)
    used = np.repeat(smooth, length) & ~took.ravel()[holes] & np.isfinite(base)
    value = np.where(used, carried, default.ravel()[holes])
    return default.ravel()[holes], value, kinds_at_holes(disparity, valid, f.left), used


def slope(frames: list[TreeFrame]) -> str:
    """The ``slope`` probe's row for one set: hole MAE by kind, default -> with the slope."""
    sums: dict[str, np.ndarray] = {}
    for f in frames:
        default, value, kinds, used = slope_fill(f)
        holes = np.flatnonzero(~remeasure_band(f.disparity, f.valid, f.left, f.right)[1])
        truth, scored = f.truth.ravel()[holes], f.truth_valid.ravel()[holes]
        for code, kind in [*HOLE_KINDS.items(), (0, "all")]:
            at = scored & ((kinds == code) | (code == 0))
            errors = [np.abs(default - truth)[at].sum(), np.abs(value - truth)[at].sum()]
            sums[kind] = sums.get(kind, 0) + np.array([*errors, at.sum(), (at & used).sum()])
    return " | ".join(
        f"{kind}: {d / n:.2f} -> {v / n:.2f} ({v / max(d, 1e-9):.2f}x, {100 * u / n:.0f} %)"
        for kind, (d, v, n, u) in sums.items()
        if n > 0
    )


def confidence_of(fill: FilledFrame) -> np.ndarray:
    """A fill's confidence, which a filler with a table always gives."""
    assert fill.confidence is not None, "the filler reads the confidence table"
    return fill.confidence


def blend(root: Path, name: str, frames: list[TreeFrame], model: str) -> str:
    """The ``blend`` probe's row for one set and guided checkpoint (under ``root``/models)."""
    table = load_confidence_table(root / "models" / "confidence.json")
    level_frames = [(f.disparity, f.valid, f.left, f.right) for f in frames]
    level = tree_level(table, DEFAULT, [level_frames[i] for i in sampled(len(frames))])
    leveled = table.at_level(level.level if level is not None else 1.0)
    loaded = load_checkpoint(root / "models" / model, GUIDED_KIND)
    guided = network_filler(loaded, torch.device("cpu"), table=leveled)
    default = classical_filler(DEFAULT, leveled)
    sums = np.zeros(len(BLEND_WEIGHTS) + 2)
    pixels = 0
    for f in frames:
        codes = encode_disparity(f.disparity, f.valid)
        fills = [filler.fill(codes, f.left, f.right) for filler in (default, guided)]
        holes = ~f.valid & f.truth_valid
        value_d, value_g = (decode_disparity(fill.disparity)[0][holes] for fill in fills)
        b_d, b_g = (scale_from_confidence(confidence_of(fill))[holes] for fill in fills)
        truth = f.truth[holes]
        mixes = [w * value_g + (1 - w) * value_d for w in BLEND_WEIGHTS]
        mixes.append(value_g * b_d / (b_d + b_g) + value_d * b_g / (b_d + b_g))
        sums[:-1] += [np.abs(mix - truth).sum() for mix in mixes]
        sums[-1] += np.minimum(np.abs(value_d - truth), np.abs(value_g - truth)).sum()
        pixels += holes.sum()
    mae = sums / pixels
    weights = " | ".join(f"{m:.3f}" for m in mae[: len(BLEND_WEIGHTS)])
    return f"{name} | {model} | {weights} | {mae[-2]:.3f} | {mae[-1]:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=Path(), help="the root holding data/")
    parser.add_argument("--frames", type=int, default=20, help="frames per set (first N)")
    parser.add_argument("--probes", nargs="+", choices=PROBES, default=PROBES)
    args = parser.parse_args()
    start = time.perf_counter()
    sets = {name: list(tree_frames(args.data, name, args.frames)) for name in SETS}
    if "coarse" in args.probes:
        print("coarse: | factor | kind | holes it measures | default there | coarse there |")
        for name, frames in sets.items():
            print(f"{name}:")
            coarse(frames)
    if "stricter" in args.probes:
        print(
            "stricter: | set | hidden | share | Spearman | median ratio | default hidden / true |"
        )
        for name, frames in sets.items():
            for row in stricter(frames):
                print(f"| {name} | {row} |", flush=True)
    if "cross check" in args.probes:
        print("cross check: | set | kinds | holes changed | default | cross-checked |")
        for name, frames in sets.items():
            for label, kinds in KIND_SETS.items():
                print(f"| {name} | {label} | {cross_check(frames, kinds)} |", flush=True)
    if "slope" in args.probes:
        print("slope: | set | hole MAE by kind, default -> slope (share of holes it moves) |")
        for name, frames in sets.items():
            print(f"| {name} | {slope(frames)} |", flush=True)
    if "blend" in args.probes:
        weights = " | ".join(f"w = {w}" for w in BLEND_WEIGHTS)
        print(f"blend: | set | model | {weights} | by confidence | oracle |")
        for name, model in BLEND_MODELS:
            print(f"| {blend(args.data, name, sets[name], model)} |", flush=True)
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
