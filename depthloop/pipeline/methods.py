"""The methods an evaluate stage scores: each a way of filling a frame's holes, with its kind.

The classical fills (``baseline_methods``, ``classical``), the paper's networks
(``network_methods``, ``paper``: ``loop_final``, generation K as ``fill@K`` wrote it, and
``completion``) and the fillers that give a confidence (``confident_methods``: the learned
guided fillers, ``learned``), each run as ``depthloop fill`` runs it, at the frame's resolution.
``tree_levels`` states the classical fills' expected errors at the scored tree's level.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from depthloop.fill.confidence import ConfidenceTable
from depthloop.fill.filler import CLASSICAL_FILLS, Filler, classical_filler, network_filler
from depthloop.fill.inference import predict_native
from depthloop.fill.level import Level, sampled, tree_level
from depthloop.fill.stereo import STEREO_FILLS
from depthloop.io.cityscapes import (
    decode_disparity,
    read_frame_index,
)
from depthloop.network.checkpoint import LoadedModel
from depthloop.pipeline.scoring import SCORED_SPLIT, read_scored_frame

# (measured codes, RGB, right RGB or None) -> codes
CodesFn = Callable[[np.ndarray, np.ndarray, np.ndarray | None], np.ndarray]
# the kind of every method row: a classical fill, the paper's networks, or a learned fill of ours
CLASSICAL, PAPER, LEARNED = "classical", "paper", "learned"


@dataclasses.dataclass(frozen=True)
class Method:
    """One way of filling a frame's holes, as ``evaluate`` runs, scores and times it."""

    fill: CodesFn  # timed; the hidden protocol's fill, and the ground-truth one unless stored
    kind: str = CLASSICAL  # what it is: classical, paper (the reproduction) or learned (ours)
    output: CodesFn | None = None  # raw output, Eq. 3's P^; None: the fill itself
    stored: Path | None = None  # a generation on disk holding the ground-truth protocol's fill
    # the filler that gives the ground-truth protocol's fill with its per-pixel confidence,
    # in one pass (None: the method gives no confidence)
    confident: Filler | None = None
    needs_right: bool = False  # reads the right view (rightImg8bit/ of the prepared tree)


def codes_fn(filler: Filler) -> CodesFn:
    """The filled codes of ``filler.fill``: what a method is timed on and scored by."""
    return lambda measured, rgb, right: filler.fill(measured, rgb, right).disparity


def tree_levels(
    prepared: Path, gen0: Path, table: ConfidenceTable, right_views: bool
) -> dict[str, Level]:
    """The level (``depthloop.fill.level``) of each fill of ``table`` on the scored frames of
    ``prepared`` (measured maps in ``gen0``), as ``depthloop fill`` measures it on a tree: on
    up to ``LEVEL_FRAMES`` of them (``sampled``); the stereo fills only with ``right_views``,
    and only the fills whose hidden MAE the table holds."""
    frames = read_frame_index(prepared / "frames.csv", [SCORED_SPLIT])
    chosen = [frames[index] for index in sampled(len(frames))]
    inputs = []
    for frame in chosen:
        measured, rgb, right = read_scored_frame(prepared, gen0, frame, right_views)
        inputs.append((*decode_disparity(measured), rgb, right))
    names = [n for n in table.fills if right_views or n not in STEREO_FILLS]
    levels = {name: tree_level(table, name, inputs) for name in names}
    return {name: level for name, level in levels.items() if level is not None}


def baseline_methods(
    right_views: bool = True,
    confidence_table: ConfidenceTable | None = None,
    levels: dict[str, Level] | None = None,
) -> dict[str, Method]:
    """The classical fills, each judged on its own fill; those that read the right view only
    with ``right_views``. With ``confidence_table`` the fills it holds are scored on their
    confidence too (timed, and run by the hidden protocol, without it), each at its level of
    ``levels`` (``tree_levels``) where given."""

    def method(name: str) -> Method:
        filler = classical_filler(name)
        confident = None
        if confidence_table is not None and name in confidence_table.fills:
            table = confidence_table
            if levels is not None and name in levels:
                table = table.at_level(levels[name].level)
            confident = classical_filler(name, table)
        return Method(fill=codes_fn(filler), confident=confident, needs_right=filler.needs_right)

    return {
        name: method(name)
        for name in CLASSICAL_FILLS
        if right_views or not classical_filler(name).needs_right
    }


def network_methods(
    loop: LoadedModel, completion: LoadedModel, final: Path | None, device: torch.device
) -> dict[str, Method]:
    """The paper's networks, run as ``depthloop fill`` runs them (at the frame's resolution):
    ``loop_final`` (generation K from ``final`` when given) and ``completion``."""

    def output(loaded: LoadedModel) -> CodesFn:  # Eq. 3's P^: the raw network output
        return lambda measured, rgb, _right: predict_native(loaded, measured, rgb, device)

    return {
        "loop_final": Method(
            kind=PAPER,
            fill=codes_fn(network_filler(loop, device)),
            output=output(loop),
            stored=final,
        ),
        "completion": Method(
            kind=PAPER, fill=codes_fn(network_filler(completion, device)), output=output(completion)
        ),
    }


def confident_methods(fillers: dict[str, Filler], kind: str = LEARNED) -> dict[str, Method]:
    """One row per filler that gives a confidence (the learned guided fillers of
    experiments/guided/dvc.yaml), scored on its fill and on how its confidence ranks and
    states its errors."""

    return {
        name: Method(kind=kind, fill=codes_fn(filler), confident=filler)
        for name, filler in fillers.items()
    }
