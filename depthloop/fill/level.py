"""A tree's level: how hard the holes of the tree a fill completes are, against the confidence
table's calibration frames, from the tree's own measured pixels.

A tree has no ground truth at its holes, but it has measurements. Hidden in the tree's own kinds
and shares of hole (``depthloop.data.hiding.hide_like_kinds``, the hiding the evaluate
stages' kinds protocol scores by), a fill's MAE at them says how hard the
tree is for that fill. ``calibrate_confidence`` measures the same on its calibration frames
(each fill's ``hidden_mae`` in the table). The ratio of the two is the tree's ``level``, and the
table states its expected errors at that level (``ConfidenceTable.at_level``).

Hidden measurements err less than true holes (the matcher found them), by a similar factor on
every set, so their ratio carries over from the calibration frames to the tree: at its level
the default states its error nearer its true error on every scored set (docs/results.md has
each fill's mean b / MAE). For the fills of the map alone it does not carry over to the real
frames, whose hidden band errs more than their true band. The level is one number per tree and
fill; nothing in it is fitted.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from depthloop.data.hiding import hide_like_kinds
from depthloop.errors import DepthloopError
from depthloop.fill.confidence import ConfidenceTable
from depthloop.fill.filler import classical_fill

LEVEL_SEED = 11  # the i-th frame a level is measured on hides with default_rng([LEVEL_SEED, i])
LEVEL_FRAMES = 16  # a tree's level is measured on at most this many of its frames, spread evenly
# a level is measured on at least this many hidden measurements: the mean of fewer |errors| is
# decided by the few pixels drawn, and the table's errors stated at it could be many times too
# small (too sure) or too large
MIN_LEVEL_PIXELS = 100


class LevelNotMeasured(DepthloopError):
    """Too few measured pixels in the sampled frames to measure a tree's level on."""


# (disparity float32 px, valid bool, left RGB, right RGB or None) of one frame
LevelFrame = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


@dataclass(frozen=True)
class Level:
    """A tree's level for one fill: ``level`` = ``hidden_mae`` (px, the fill's MAE at the
    tree's hidden measurements, ``pixels`` of them over ``frames`` frames) over the table's."""

    level: float
    hidden_mae: float
    pixels: int
    frames: int

    def describe(self, name: str) -> str:
        """One line for the command's output."""
        reference = self.hidden_mae / self.level
        return (
            f"confidence level {self.level:.3g}: the {name} fill errs {self.hidden_mae:.3g} px "
            f"at {self.pixels} measured pixels of {self.frames} frame(s) hidden like their "
            f"holes, {reference:.3g} px at the table's calibration frames"
        )


def hidden_error(
    name: str,
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray,
    right: np.ndarray | None,
    rng: np.random.Generator,
) -> tuple[float, int]:
    """(sum of |error| px, pixels) of the classical fill ``name`` at the measured pixels of one
    frame hidden in its own kinds of hole (``hide_like_kinds`` drawing from ``rng``), against
    their measurement."""
    hidden = hide_like_kinds(disparity, valid, rgb, rng)
    kept = valid & ~hidden
    if not kept.any():
        return 0.0, 0
    reduced = np.where(kept, disparity, np.float32(0)).astype(np.float32)
    filled = classical_fill(name, reduced, kept, rgb, right)
    return float(np.abs(filled - disparity)[hidden].sum(dtype=np.float64)), int(hidden.sum())


def level_rng(index: int) -> np.random.Generator:
    """The hiding of the ``index``-th frame a level (or a table's ``hidden_mae``) is measured on."""
    return np.random.default_rng([LEVEL_SEED, index])


def sampled(count: int, limit: int = LEVEL_FRAMES) -> list[int]:
    """Indices of at most ``limit`` of ``count`` frames, spread evenly (all when fewer)."""
    if count <= limit:
        return list(range(count))
    return sorted({int(i) for i in np.linspace(0, count - 1, limit).round()})


def hidden_mae(name: str, frames: Iterable[LevelFrame]) -> tuple[float, int, int]:
    """(MAE px, pixels, frames) of the classical fill ``name`` at the hidden measurements of
    ``frames``, the i-th hiding with ``level_rng(i)``."""
    total, pixels, count = 0.0, 0, 0
    for index, (disparity, valid, rgb, right) in enumerate(frames):
        error, hidden = hidden_error(name, disparity, valid, rgb, right, level_rng(index))
        total, pixels, count = total + error, pixels + hidden, count + 1
    return (total / pixels if pixels else float("nan")), pixels, count


def tree_level(table: ConfidenceTable, name: str, frames: Iterable[LevelFrame]) -> Level | None:
    """The level of the tree ``frames`` come from, for the classical fill ``name`` of ``table``.

    The level is the fill's MAE at the frames' measured pixels hidden in their own kinds of
    hole (``hide_like_kinds``; the i-th frame drawn with ``level_rng(i)``), over the table's
    ``hidden_mae`` at the calibration frames; ``table.at_level(level.level)`` states the
    table's errors at it (the module's docstring says why this carries over). Nothing in it
    is fitted.

    Args:
        table: a ``ConfidenceTable`` (``load_confidence_table``) holding ``name``.
        name: one of the table's classical fills.
        frames: the tree's frames to measure on (the caller picks them: ``sampled``, at most
            ``LEVEL_FRAMES`` spread evenly), each ``(disparity, valid, left, right)``:
            float32 (H, W) px with 0 at holes, bool (H, W), uint8 (H, W, 3) RGB, and the
            right view uint8 (H, W, 3) or None (a stereo fill needs it).

    Returns:
        The ``Level``: ``level`` (> 1: the tree's holes are harder than the calibration
        frames'), ``hidden_mae`` (px), the hidden ``pixels`` and the ``frames`` it was
        measured on; None where the table holds no hidden MAE > 0 for the fill (nothing to
        measure the level against).

    Raises:
        LevelNotMeasured: a ``DepthloopError``: fewer than ``MIN_LEVEL_PIXELS`` measured
            pixels were hidden (the mean of fewer errors is decided by the few pixels drawn).
        KeyError: ``name`` is not a fill of ``table``.

    Example:
        >>> import json
        >>> import tempfile
        >>> from pathlib import Path
        >>> import numpy as np
        >>> import depthloop
        >>> from depthloop.fill.confidence import TABLE_VERSION
        >>> entry = {"two_sided": [[1.0]], "one_sided": [[1.0]], "remeasured": None,
        ...          "nearby_surface": None, "hidden_mae": 0.5}  # px at the calibration frames
        >>> data = {"version": TABLE_VERSION, "fills": {"background": entry}}
        >>> data |= {"distance_edges": [], "gap_edges": [], "spread_edges": []}
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     _ = Path(tmp, "confidence.json").write_text(json.dumps(data))
        ...     table = depthloop.load_confidence_table(Path(tmp, "confidence.json"))
        >>> rng = np.random.default_rng(0)
        >>> ys, xs = np.mgrid[0:32, 0:48]
        >>> valid = rng.random((32, 48)) > 0.3
        >>> disparity = np.where(valid, 4.0 + 0.05 * xs + 0.02 * ys, 0).astype(np.float32)
        >>> frames = [(disparity, valid, np.zeros((32, 48, 3), np.uint8), None)]
        >>> level = depthloop.tree_level(table, "background", frames)
        >>> print(level.describe("background"))
        confidence level 1.21: the background fill errs 0.607 px at 579 measured pixels of 1
        frame(s) hidden like their holes, 0.5 px at the table's calibration frames
    """
    reference = table.fills[name].hidden_mae
    if reference is None or not reference > 0:
        return None
    mae, pixels, count = hidden_mae(name, frames)
    if pixels < MIN_LEVEL_PIXELS:
        raise LevelNotMeasured(
            f"{pixels} measured pixel(s) to hide in {count} frame(s), fewer than the "
            f"{MIN_LEVEL_PIXELS} a level is measured on: the tree's confidence level cannot be "
            "measured; give it with --confidence-level (1: as calibrated)"
        )
    return Level(mae / reference, mae, pixels, count)
