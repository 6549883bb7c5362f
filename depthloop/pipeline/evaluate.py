"""``evaluate``: every hole-filling method on the same test holes, scored honestly.

Methods, each row with its ``kind``: the classical fills (``classical``), ``loop_final``
(generation K as ``fill@K`` wrote it, timed as predict-then-fill) and ``completion`` (the
paper's networks: ``paper``), and ``guided_<name>``, the guided fillers (``learned``), which
are also scored on how their confidence ranks their errors (``sparsification``) and states them
(``calibration``), as are the classical fills given the expected-error table of
``calibrate_confidence`` (``depthloop.fill.confidence``); ``depthloop.pipeline.methods``
builds them. Every method runs as ``depthloop fill`` runs it, at the frame's resolution, so the
same code scores the test split and the shifted camera. Three protocols, each scored by
``depthloop.evaluation.metrics`` (``scored_frame`` makes a frame's maps for all three,
``score_method`` fills and scores them):

- ground truth (synthetic data): each method fills the measured map; ``summarise`` of the fill
  gives the ``hole_*`` errors against ground truth on the holes. Eq. 3's target is generation K
  (the paper's own, circular target) and its P^ is the method's raw output: the network output
  for the learned methods, the fill itself for a baseline (whose measured-pixel fields are
  therefore trivially perfect; compare methods on the ``hole_*`` fields).
- hidden mask (any data, real Cityscapes included): frame i loses the measured pixels that are
  holes in frame ``(i + donor_offset) mod n``, each method fills the reduced map, and only those
  hidden pixels are scored against their measurement (``hidden_*``). On data with ground truth
  the ``protocol`` entry says how well this ranking agrees with the ground-truth one.
- hidden like its holes (any data): frame i loses measured pixels in the kinds and shares of
  its own holes (``depthloop.data.hiding.hide_like_kinds``: a fresh left band, the
  far side of measured jumps, low-texture pixels, its other holes moved; seeded by the frame's
  index), scored the same way (``kind_hidden_*``), with its own agreement (``kinds_*``). It is
  the hiding the guided filler adapts with, so a filler adapted on these frames is favoured
  by it: judge that one on the ground truth.

Every fill is checked to keep the measured pixels of its input exact.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr
from tqdm import tqdm

from depthloop.data.hiding import hide_donor_holes, hide_like_kinds
from depthloop.errors import DepthloopError, file_error
from depthloop.evaluation.method_panels import all_methods_panel, method_panel, write_panels
from depthloop.evaluation.metrics import (
    FrameInputs,
    calibration,
    score_frame,
    sparsification,
    summarise,
)
from depthloop.evaluation.timing import median_ms
from depthloop.fill.confidence import scale_from_confidence
from depthloop.fill.level import Level
from depthloop.io.atomic import write_json, write_text
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
)
from depthloop.io.guards import check_stage_outputs
from depthloop.io.panels import PANEL_ENTRIES
from depthloop.params import Params
from depthloop.pipeline.methods import Method
from depthloop.pipeline.scoring import SCORED_SPLIT, read_scored_frame, score_inputs
from depthloop.stereo.holes import BAND, HOLE_KINDS, RIGHT_VIEWS, has_right_views, kind_map

# the hidden protocol reports the hole errors of ``summarise`` under these names
HIDDEN_FIELDS = {
    "hole_mae_px": "hidden_mae_px",
    "hole_bad1_pct": "hidden_bad1_pct",
    "hole_absrel": "hidden_absrel",
    "hole_unfilled_pct": "hidden_unfilled_pct",
}
# the protocol hiding pixels like the frame's own holes: the same fields under this prefix
KIND_PREFIX = "kind_"
KIND_HIDING_SEED = 7  # the kinds protocol's masks: frame i hides with default_rng([seed, i])
# how far the hidden protocol can be trusted, from the methods scored by both protocols; the
# kinds protocol's agreement has the same fields under AGREEMENT_KIND_PREFIX
AGREEMENT_FIELDS = ("spearman_hidden_vs_hole_mae", "median_hidden_over_hole_mae")
AGREEMENT_KIND_PREFIX = "kinds_"


def check_measured_kept(name: str, frame: Frame, measured: np.ndarray, filled: np.ndarray) -> None:
    """Raise DepthloopError unless ``filled`` holds every measured pixel of ``measured`` exactly."""
    if filled.dtype != np.uint16 or filled.shape != measured.shape:
        raise DepthloopError(
            f"{frame.stem}: method {name} returned {filled.dtype} {filled.shape}, "
            f"expected uint16 codes of shape {measured.shape}"
        )
    changed = int(np.count_nonzero((measured > 0) & (filled != measured)))
    if changed:
        raise DepthloopError(
            f"{frame.stem}: method {name} changed {changed} measured pixels; "
            "a fill must keep every measured pixel exactly as measured"
        )


def with_fill(base: FrameInputs, predicted: np.ndarray, filled: np.ndarray) -> FrameInputs:
    """``base`` judging another method: its raw output and its fill, from codes."""
    filled_d, filled_valid = decode_disparity(filled)
    return dataclasses.replace(
        base, predicted=decode_disparity(predicted)[0], filled=filled_d, filled_valid=filled_valid
    )


def hidden_inputs(base: FrameInputs, reduced: np.ndarray, filled: np.ndarray) -> FrameInputs:
    """Score a fill of the ``reduced`` map on the hidden pixels only, against their measurement.

    The reduced map is the method's input (its holes: the frame's own and the hidden pixels);
    the original measurement stands in for ground truth, valid only where measured. The metrics'
    hole pixels, ``~input_valid & reference_valid``, are then exactly the hidden pixels.
    """
    reduced_d, reduced_valid = decode_disparity(reduced)
    filled_d, filled_valid = decode_disparity(filled)
    return dataclasses.replace(
        base,
        predicted=filled_d,  # Eq. 3 fields of this row are not reported
        measured=reduced_d,
        measured_valid=reduced_valid,
        filled=filled_d,
        filled_valid=filled_valid,
        ground_truth=base.measured,
        ground_truth_valid=base.measured_valid,
        kind_masks=None,  # the kinds of the frame's own holes, not of the hidden pixels
    )


def kind_masks(kinds: np.ndarray) -> dict[str, np.ndarray]:
    """The holes of a measured map by kind (its ``kind_map``, from the map and the left view
    alone), each scored apart (``by_kind_*``); the band is scored apart already (``band_*``)."""
    return {name: kinds == code for code, name in HOLE_KINDS.items() if code != BAND}


def hidden_summary(rows: list[dict[str, float]], prefix: str = "") -> dict[str, float]:
    """A hidden protocol's hole errors of ``summarise``, under ``{prefix}hidden_*`` names."""
    summary = summarise(rows)
    return {prefix + hidden: summary[hole] for hole, hidden in HIDDEN_FIELDS.items()}


def protocol_agreement(
    table: Mapping[str, Mapping[str, float | str]], prefix: str = ""
) -> dict[str, float]:
    """Spearman rank correlation of hidden (``{prefix}hidden_mae_px``) vs ground-truth hole
    MAE over methods, and the median hidden / true ratio (``table``: the method rows of the
    metrics, each with its ``kind``); the kinds protocol's (``prefix`` KIND_PREFIX) under
    AGREEMENT_KIND_PREFIX.

    Empty when the methods have no ground-truth scores; NaN with fewer than two finite pairs.
    """
    names = [(AGREEMENT_KIND_PREFIX if prefix else "") + field for field in AGREEMENT_FIELDS]
    if not all("hole_mae_px" in row for row in table.values()):
        return {}
    hidden = np.array([row[f"{prefix}hidden_mae_px"] for row in table.values()], np.float64)
    hole = np.array([row["hole_mae_px"] for row in table.values()], np.float64)
    usable = np.isfinite(hidden) & np.isfinite(hole) & (hole > 0)
    if usable.sum() < 2:
        return dict.fromkeys(names, float("nan"))
    rho = float(spearmanr(hidden[usable], hole[usable]).statistic)
    ratio = float(np.median(hidden[usable] / hole[usable]))
    return dict(zip(names, (rho, ratio), strict=True))


@dataclasses.dataclass
class MethodRows:
    """One method's per-frame scores under each protocol, and the |error| and confidence of
    its scored hole pixels on each frame where it gives a confidence (``error_frames``: which)."""

    truth: list[dict[str, float]] = dataclasses.field(default_factory=list)
    hidden: list[dict[str, float]] = dataclasses.field(default_factory=list)
    kinds: list[dict[str, float]] = dataclasses.field(default_factory=list)
    errors: list[np.ndarray] = dataclasses.field(default_factory=list)
    confidences: list[np.ndarray] = dataclasses.field(default_factory=list)
    error_frames: list[int] = dataclasses.field(default_factory=list)

    def scores(self, chosen: list[int], accuracy: bool) -> dict[str, float]:
        """``method_scores`` on the frames ``chosen`` (indices); without ``accuracy`` (no
        generation K on these frames: Eq. 3 has no target) its ``accuracy`` dropped."""
        kept = [k for k, index in enumerate(self.error_frames) if index in chosen]
        row = method_scores(
            [self.truth[index] for index in chosen],
            [self.hidden[index] for index in chosen],
            [self.errors[k] for k in kept],
            [self.confidences[k] for k in kept],
            [self.kinds[index] for index in chosen],
        )
        if not accuracy:
            del row["accuracy"]
        return row


@dataclasses.dataclass(frozen=True)
class ScoredFrame:
    """One test frame as the three protocols score it."""

    measured: np.ndarray  # uint16 codes: what every method fills (the ground-truth protocol)
    rgb: np.ndarray
    right: np.ndarray | None
    reduced: np.ndarray  # the hidden protocol's map: the donor frame's holes hidden too
    reduced_like: np.ndarray  # the kinds protocol's: measured pixels hidden like its holes
    base: FrameInputs  # what ``score_frame`` compares a fill with, its kinds of hole included
    kind_hidden: int  # how many pixels the kinds protocol hid


def check_protocol(
    prepared: Path, count: int, donor_offset: int, panel_frame: int, methods: dict[str, Method]
) -> bool:
    """Refuse a test split the hidden protocol cannot score, a panel frame past it, or a
    method reading right views the tree lacks; whether the tree has right views."""
    if count < 2:
        raise file_error(
            prepared / "frames.csv",
            f"the hidden-mask protocol needs at least 2 {SCORED_SPLIT} frames, found {count}",
        )
    if donor_offset % count == 0:
        raise DepthloopError(
            f"evaluate.donor_offset {donor_offset} is a multiple of the {count} {SCORED_SPLIT} "
            "frames: each frame would borrow its own holes and hide nothing; pick another offset"
        )
    if panel_frame >= count:
        raise DepthloopError(
            f"evaluate.panel_frame {panel_frame} is past the last of {count} {SCORED_SPLIT} frames"
        )
    right = has_right_views(prepared)  # read where there: the guided filler uses it
    if not right and any(method.needs_right for method in methods.values()):
        names = ", ".join(name for name, method in methods.items() if method.needs_right)
        raise file_error(prepared, f"has no {RIGHT_VIEWS}/, which {names} read")
    return right


def scored_frame(
    prepared: Path,
    gen0: Path,
    final: Path | None,
    frames: list[Frame],
    index: int,
    donor_offset: int,
    right: bool,
) -> ScoredFrame:
    """Frame ``index`` of ``frames`` with the maps of the three protocols: its measured map,
    the map without the holes of frame ``index + donor_offset`` too, and the map hidden like
    its own holes (seeded by ``index``)."""
    frame = frames[index]
    measured, rgb, right_rgb = read_scored_frame(prepared, gen0, frame, right)
    donor_frame = frames[(index + donor_offset) % len(frames)]
    donor = read_disparity(frame_path(gen0, "disparity", donor_frame))
    if donor.shape != measured.shape:
        raise file_error(
            frame_path(gen0, "disparity", donor_frame),
            f"size {donor.shape[1]}x{donor.shape[0]} differs from the frame it lends its "
            f"holes to ({frame.stem}, {measured.shape[1]}x{measured.shape[0]})",
        )
    reduced = hide_donor_holes(measured, donor)
    if not (reduced > 0).any():
        raise DepthloopError(
            f"{frame.stem}: the holes of donor frame {donor_frame.stem} cover every measured "
            "pixel, nothing is left to fill from; change evaluate.donor_offset"
        )
    disparity, valid = decode_disparity(measured)
    kinds = kind_map(disparity, valid, rgb)
    like_holes = hide_like_kinds(
        disparity, valid, rgb, np.random.default_rng([KIND_HIDING_SEED, index]), kinds=kinds
    )
    reduced_like = np.where(like_holes, np.uint16(0), measured)
    target = measured if final is None else read_disparity(frame_path(final, "disparity", frame))
    base = score_inputs(
        prepared, frame, target=target, predicted=target, measured=measured, filled=measured
    )
    base = dataclasses.replace(base, kind_masks=kind_masks(kinds))
    hidden = int(np.count_nonzero(like_holes))
    return ScoredFrame(measured, rgb, right_rgb, reduced, reduced_like, base, hidden)


def score_method(
    name: str, method: Method, frame: Frame, index: int, scored: ScoredFrame, rows: MethodRows
) -> np.ndarray:
    """Fill ``scored`` with ``method`` under each protocol and add its scores to ``rows``
    (each fill checked to keep its input's measured pixels); its fill of the measured map."""
    measured, rgb, right, base = scored.measured, scored.rgb, scored.right, scored.base
    confidence = None
    if method.stored is not None:
        filled = read_disparity(frame_path(method.stored, "disparity", frame))
    elif method.confident is not None:
        result = method.confident.fill(measured, rgb, right)
        filled, confidence = result.disparity, result.confidence
    else:
        filled = method.fill(measured, rgb, right)
    check_measured_kept(name, frame, measured, filled)
    if confidence is not None and base.ground_truth is not None:
        holes = ~base.measured_valid & base.ground_truth_valid
        error = decode_disparity(filled)[0][holes] - base.ground_truth[holes]
        rows.errors.append(np.abs(error))
        rows.confidences.append(confidence[holes])
        rows.error_frames.append(index)
    predicted = filled if method.output is None else method.output(measured, rgb, right)
    rows.truth.append(score_frame(with_fill(base, predicted, filled)))
    hidden_filled = method.fill(scored.reduced, rgb, right)
    check_measured_kept(name, frame, scored.reduced, hidden_filled)
    rows.hidden.append(score_frame(hidden_inputs(base, scored.reduced, hidden_filled)))
    like_filled = method.fill(scored.reduced_like, rgb, right)
    check_measured_kept(name, frame, scored.reduced_like, like_filled)
    rows.kinds.append(score_frame(hidden_inputs(base, scored.reduced_like, like_filled)))
    return filled


def evaluate(
    prepared: Path,
    gen0: Path,
    final: Path | None,
    methods: dict[str, Method],
    *,
    donor_offset: int,
    panel_frame: int,
    timing_frames: int,
    frame_panels: bool = False,
    group_by_city: bool = False,
) -> tuple[dict, dict[str, np.ndarray]]:
    """Score, time and draw ``methods`` on the test split; return (metrics, panels by method).

    ``final`` is generation K, Eq. 3's target (None on frames the loop never ran on: no
    ``accuracy`` then). Metrics hold one entry per method (its ``kind``, the ``summarise``
    fields of its fill, its ``hidden_*`` scores, for a filler with a confidence its
    ``sparsification`` scores, and ``ms_per_frame``, the median over the first
    ``timing_frames`` frames of one call each) and a ``protocol`` entry. Panels: one per method
    (RGB | measured | its fill | ground truth) of frame ``panel_frame``, or with
    ``frame_panels`` one per frame, named by its stem, with every method's fill. With
    ``group_by_city`` the metrics also hold ``groups``: per city of the frames (the real tree's
    matchers), every method's scores on that city's frames alone (``method_scores``).
    """
    frames = read_frame_index(prepared / "frames.csv", [SCORED_SPLIT])
    count = len(frames)
    right = check_protocol(prepared, count, donor_offset, panel_frame, methods)
    rows = {name: MethodRows() for name in methods}
    hidden_pixels = measured_pixels = kind_hidden_pixels = 0
    timing_inputs: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []
    panels: dict[str, np.ndarray] = {}
    for index, frame in enumerate(tqdm(frames, desc="evaluate")):
        scored = scored_frame(prepared, gen0, final, frames, index, donor_offset, right)
        measured, rgb = scored.measured, scored.rgb
        hidden_pixels += int(np.count_nonzero((measured > 0) & (scored.reduced == 0)))
        measured_pixels += int(np.count_nonzero(measured > 0))
        kind_hidden_pixels += scored.kind_hidden
        fills = {
            name: score_method(name, method, frame, index, scored, rows[name])
            for name, method in methods.items()
        }
        if frame_panels:
            panels[frame.stem] = all_methods_panel(rgb, measured, scored.base, fills)
        elif index == panel_frame:
            for name, filled in fills.items():
                panels[name] = method_panel(rgb, measured, scored.base, name, filled)
        if len(timing_inputs) < timing_frames:
            timing_inputs.append((measured, rgb, scored.right))
    every, accuracy = list(range(count)), final is not None
    table = {}
    for name, method in methods.items():
        row = {"kind": method.kind} | rows[name].scores(every, accuracy)
        table[name] = row | {"ms_per_frame": median_ms(method.fill, timing_inputs)}
    protocol = {
        "donor_offset": donor_offset,
        "hidden_pct_of_measured": 100.0 * hidden_pixels / measured_pixels,
        "kind_hidden_pct_of_measured": 100.0 * kind_hidden_pixels / measured_pixels,
    }
    protocol |= protocol_agreement(table) | protocol_agreement(table, KIND_PREFIX)
    metrics: dict = {"frames": count, "timing_frames": len(timing_inputs)} | table
    if group_by_city:
        cities = list(dict.fromkeys(frame.city for frame in frames))
        metrics["groups"] = {}
        for city in cities:
            chosen = [index for index, frame in enumerate(frames) if frame.city == city]
            metrics["groups"][city] = {"frames": len(chosen)} | {
                name: rows[name].scores(chosen, accuracy) for name in methods
            }
    return metrics | {"protocol": protocol}, panels


def method_scores(
    rows: list[dict[str, float]],
    hidden_rows: list[dict[str, float]],
    errors: list[np.ndarray],
    confidences: list[np.ndarray],
    kind_rows: list[dict[str, float]] | None = None,
) -> dict[str, float]:
    """A method's scores over some frames: ``summarise`` of its per-frame rows, the hidden
    protocol's, the kinds protocol's (``kind_rows``, when given), and for a filler with a
    confidence (``errors``: the |error| of its scored hole pixels per frame, ``confidences``
    theirs) ``sparsification`` and ``calibration``."""
    row = summarise(rows) | hidden_summary(hidden_rows)
    if kind_rows:
        row |= hidden_summary(kind_rows, KIND_PREFIX)
    if errors:
        error, confidence = np.concatenate(errors), np.concatenate(confidences)
        row |= sparsification(error, confidence)
        row |= calibration(error, scale_from_confidence(confidence))
    return row


# the bar chart of each set: one row per method, its kind and hole MAE (the ground-truth
# protocol's where the set has ground truth, else the hidden protocol's)
PLOT_FIELDS = ("method", "kind", "hole_mae_px")


def plot_rows(metrics: dict) -> list[tuple[str, str, float]]:
    """(method, kind, hole MAE px) of every method row of ``evaluate``'s metrics, best first."""
    rows = [
        (name, row["kind"], float(row["hole_mae_px" if "hole_mae_px" in row else "hidden_mae_px"]))
        for name, row in metrics.items()
        if isinstance(row, dict) and "kind" in row
    ]
    return sorted(rows, key=lambda row: row[2])


def write_plot(path: Path, metrics: dict) -> None:
    """``plot_rows`` as a CSV that ``dvc plots show`` draws (``PLOT_FIELDS``)."""
    lines = [",".join(PLOT_FIELDS)] + [f"{n},{k},{mae:.4f}" for n, k, mae in plot_rows(metrics)]
    write_text(path, "\n".join(lines) + "\n")


def print_scores(metrics: dict, names: list[str], levels: dict[str, Level] | None) -> None:
    """The stage's log: each method's hole and hidden MAE and time, the levels, the protocol's
    agreement and, per city of the frames, each method's hole MAE."""
    for name in names:
        row = metrics[name]
        scores = [f"{key} {row[key]:.4g}" for key in ("hole_mae_px", "hidden_mae_px") if key in row]
        print(f"evaluate {name}: " + ", ".join([*scores, f"ms {row['ms_per_frame']:.3g}"]))
    for name, level in (levels or {}).items():
        print(f"evaluate {level.describe(name)}")
    print("evaluate protocol: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics["protocol"].items()))
    for city, group in metrics.get("groups", {}).items():
        scores = [f"{name} {group[name].get('hole_mae_px', float('nan')):.4g}" for name in names]
        print(f"evaluate {city} hole_mae_px: " + ", ".join(scores))


def add_stage_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments every evaluate stage takes: the scored tree and where its results go."""
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--gen0", type=Path, required=True)
    parser.add_argument(
        "--final", type=Path, help="generation K (absent: frames the loop never saw)"
    )
    parser.add_argument("--metrics", type=Path, required=True)
    parser.add_argument("--plot", type=Path, required=True, help="CSV: hole MAE per method")
    parser.add_argument("--panels", type=Path, required=True)
    parser.add_argument(
        "--frame-panels",
        action="store_true",
        help="one panel per frame with every method (default: one per method of one frame)",
    )
    parser.add_argument(
        "--group-by-city",
        action="store_true",
        help="also score every method per city of the frames (the real tree: one per matcher)",
    )


def check_stage_arguments(args: argparse.Namespace, inputs: list[Path | None]) -> None:
    """``check_stage_outputs`` of an evaluate stage: its outputs against ``inputs`` and the
    tree's."""
    check_stage_outputs(
        [args.prepared, args.gen0, args.final, *inputs],
        folders=[(args.panels, PANEL_ENTRIES)],
        files=[(args.metrics, ".json"), (args.plot, ".csv")],
    )


def run_stage_evaluation(
    args: argparse.Namespace,
    params: Params,
    methods: dict[str, Method],
    levels: dict[str, Level] | None,
) -> None:
    """What an evaluate stage does once it has its methods: ``evaluate`` them on the tree of
    ``args`` (``add_stage_arguments``), add the levels and thread counts, write the metrics,
    the bar chart's CSV and the panels, and print the scores."""
    import cv2  # the stage pins OpenCV's threads to torch's before any fill runs

    metrics, panels = evaluate(
        args.prepared,
        args.gen0,
        args.final,
        methods,
        donor_offset=params.evaluate.donor_offset,
        panel_frame=params.evaluate.panel_frame,
        timing_frames=params.completion.timing_frames,
        frame_panels=args.frame_panels,
        group_by_city=args.group_by_city,
    )
    if levels:
        metrics["confidence_levels"] = {
            name: dataclasses.asdict(level) for name, level in levels.items()
        }
    metrics["threads"] = torch.get_num_threads()
    metrics["opencv_threads"] = cv2.getNumThreads()
    write_json(args.metrics, metrics)
    write_plot(args.plot, metrics)
    write_panels(args.panels, panels)
    print_scores(metrics, list(methods), levels)
