"""The expected absolute error of a classical fill, per filled pixel: a calibrated lookup table.

A classical fill gives no error of its own, but every one of them fills a hole from the same
evidence, and its error follows a few facts about the hole pixel that any fill can see:

- ``spread``: how far apart the classical fills are at the pixel (px): the largest minus the
  smallest of the guided filler's candidates (``depthloop.fill.candidates.CANDIDATES``:
  the nearest measurement, the row and column backgrounds, the row interpolation). Where they
  agree every fill is close; where they disagree a fill has to choose, and a wrong choice costs
  about the spread;
- ``gap``: how far apart the disparities of its nearest measured neighbours left and right on
  its row are (px): across a depth jump a fill must pick a surface, and a wrong pick costs the
  gap; a pixel with a measurement on one side only (the left-border band, a row's end) has no
  gap and is binned by ``distance`` instead, how far it lies from the nearest measurement;
- for a stereo fill, whether the pixel was matched again from the right view
  (``depthloop.fill.stereo.remeasure_band``): then it holds a matcher's disparity, with a
  matcher's error; and whether it took another surface nearby the right view shows
  (``depthloop.fill.stereo.nearby_surface_at_holes``: seen through a gap, or thin): then it
  holds a nearby measurement of that surface, with an error of its own.

Two-sided pixels are binned by (gap, spread), one-sided ones by (distance, spread). The spread
was added to the table because on held-out randomised frames (two folds) it ranked the
default's errors better than the earlier (distance, gap) bins (docs/history.md). The
matcher's and the nearby surface's errors are one mean each; the nearby surface's needs
``min_pixels`` pixels too, else those pixels take their bins.

The features and the errors are in px, as measured. Dividing them by a disparity unit of the
frame (its median measured disparity) would let one table serve every resolution and rig in
principle; fitted on the domain-randomised frames it stated several times the error made on
the real frames of ``evaluate_real``, far more than the table in px, so it stays in px, with
bins that rise
by doubling: wider frames land in its last bins. ``fit_table`` makes the table from pooled
errors on frames with ground truth that no model trains on (stage ``calibrate_confidence``):
each bin holds the mean |error| of its pixels, so the mean expected error over the calibration
pixels is their MAE; a bin with fewer than ``min_pixels`` pixels takes its row's value (its gap
or distance bin over every spread; the fill's whole mean where the row is short too).
``expected_error`` reads it back; the confidence is ``1 / (1 + b)``, the guided filler's
encoding (``depthloop.fill.confidence.confidence_from_scale``), 1 at measured pixels.

The table's level is the calibration frames'; a tree's own holes may be easier or harder. Each
fill's entry also holds its MAE at the calibration frames' measured pixels hidden in their own
kinds of hole (``hidden_mae``), and ``depthloop.fill.level`` measures the same on the tree a
fill completes: their ratio is the tree's ``level``, and the table ``at_level`` states every
expected error times it (``expected_error``). ``fitted_error`` is the table as fitted: the gate
(``depthloop.learned.gated``) compares it with the guided filler's own error, which knows no tree's
level either.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from depthloop.errors import file_error
from depthloop.fill.candidates import candidate_fills
from depthloop.stereo.holes import hole_runs

TABLE_VERSION = 4  # bumped when the JSON layout changes; an older table is refused


@dataclass(frozen=True)
class HoleFeatures:
    """What every classical fill sees of its hole pixels: float32 arrays (H, W) in px,
    meaningful at holes (or 1-D, at the holes only: ``hole_features_at``): ``distance`` to
    the nearest measurement, ``gap`` between the row's measured neighbours (NaN with a side
    missing), ``spread`` of the classical fills."""

    distance: np.ndarray
    gap: np.ndarray
    spread: np.ndarray


def measurement_distance(valid: np.ndarray) -> np.ndarray:
    """Euclidean distance (px, float32) of every pixel to the nearest measured one (0 on
    measurements; OpenCV's 5x5 mask)."""
    return cv2.distanceTransform((~valid).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)


def _gap_at_holes(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The gap (px) between each hole's measured row neighbours, in the raster order of the
    holes, from the ends of the rows' hole runs (``depthloop.fill.classical.hole_runs``); NaN where
    a side has no measurement."""
    length, before, after, _ = hole_runs(disparity, valid)
    return np.repeat(np.abs(before - after), length)


def hole_features(
    disparity: np.ndarray, valid: np.ndarray, spread: np.ndarray | None = None
) -> HoleFeatures:
    """``HoleFeatures`` of the map ``disparity`` (float32 px) / ``valid`` (bool, at least one
    pixel) a fill completes; ``spread`` when the caller has the candidate fills already
    (``candidate_spread``). The gap is NaN at measured pixels."""
    gap = np.full(valid.shape, np.nan, np.float32)
    gap.ravel()[np.flatnonzero(~valid)] = _gap_at_holes(disparity, valid)
    if spread is None:
        spread = candidate_spread(candidate_fills(disparity, valid)[0])
    return HoleFeatures(measurement_distance(valid), gap, spread)


def hole_features_at(
    disparity: np.ndarray, valid: np.ndarray, holes: np.ndarray, spread: np.ndarray
) -> HoleFeatures:
    """``hole_features`` at the holes only: 1-D arrays at the flat indices ``holes`` (all of
    the map's holes, in raster order), ``spread`` given there; no lookup at the measured
    pixels."""
    distance = measurement_distance(valid).ravel()[holes]
    return HoleFeatures(distance, _gap_at_holes(disparity, valid), spread)


def candidate_spread(candidates: np.ndarray) -> np.ndarray:
    """The spread of the candidate fills (len(CANDIDATES), ...) in px: the largest minus the
    smallest at each pixel (0 at measured pixels, where every candidate is the measurement)."""
    return candidates.max(axis=0) - candidates.min(axis=0)


@dataclass(frozen=True)
class Bins:
    """The table's inner bin edges (px, rising) of ``distance``, ``gap`` and ``spread``."""

    distance: np.ndarray
    gap: np.ndarray
    spread: np.ndarray

    @property
    def two_sided_shape(self) -> tuple[int, int]:
        return self.gap.size + 1, self.spread.size + 1

    @property
    def one_sided_shape(self) -> tuple[int, int]:
        return self.distance.size + 1, self.spread.size + 1

    def index(self, features: HoleFeatures) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(one-sided: bool, row, column) of every pixel: a two-sided pixel's row is its gap
        bin, a one-sided pixel's its distance bin, the column its spread bin."""
        one_sided = np.isnan(features.gap)
        row = np.where(
            one_sided,
            np.digitize(features.distance, self.distance),
            np.digitize(np.nan_to_num(features.gap, nan=0.0), self.gap),
        )
        return one_sided, row, np.digitize(features.spread, self.spread)


@dataclass(frozen=True)
class FillTable:
    """One fill's expected |error| (px) by bin: ``two_sided[gap bin, spread bin]``,
    ``one_sided[distance bin, spread bin]``, ``remeasured`` (a matcher's error; None for a
    fill that matches nothing again) and ``nearby_surface`` (at the holes that took another
    surface nearby; None for a fill that takes none); ``hidden_mae``: its MAE (px) at the
    calibration frames' measured pixels hidden in their kinds of hole, the reference of a
    tree's level (None: not measured, the level stays 1)."""

    two_sided: np.ndarray  # float64 (gap bins, spread bins)
    one_sided: np.ndarray  # float64 (distance bins, spread bins)
    remeasured: float | None = None
    nearby_surface: float | None = None
    hidden_mae: float | None = None


@dataclass(frozen=True)
class ConfidenceTable:
    """The ``bins`` and a ``FillTable`` per classical fill, by name; ``level``: the tree's
    (``depthloop.fill.level``), 1 as fitted on the calibration frames."""

    bins: Bins
    fills: dict[str, FillTable]
    level: float = 1.0

    def at_level(self, level: float) -> ConfidenceTable:
        """The same table stating its errors at ``level`` (> 0) times the calibration frames'."""
        if not (np.isfinite(level) and level > 0):
            raise ValueError(f"a confidence level must be positive, got {level}")
        return dataclasses.replace(self, level=float(level))

    def expected_error(
        self,
        name: str,
        features: HoleFeatures,
        remeasured: np.ndarray | None = None,
        nearby_surface: np.ndarray | None = None,
    ) -> np.ndarray:
        """Expected |error| (float32 px, shape of the features) of fill ``name`` on the tree:
        ``fitted_error`` times the table's ``level``."""
        fitted = self.fitted_error(name, features, remeasured, nearby_surface)
        return fitted if self.level == 1.0 else fitted * np.float32(self.level)

    def fitted_error(
        self,
        name: str,
        features: HoleFeatures,
        remeasured: np.ndarray | None = None,
        nearby_surface: np.ndarray | None = None,
    ) -> np.ndarray:
        """Expected |error| (float32 px, shape of the features) of fill ``name`` as fitted on
        the calibration frames: the table's value for each pixel's bins; ``remeasured`` (bool)
        pixels take the fill's matcher error, ``nearby_surface`` (bool) ones its error where it
        took another surface nearby."""
        table = self.fills[name]
        one_sided, row, column = self.bins.index(features)
        expected = np.empty(row.shape, np.float32)
        for kind, values in ((one_sided, table.one_sided), (~one_sided, table.two_sided)):
            expected[kind] = values[row[kind], column[kind]]
        if remeasured is not None and table.remeasured is not None:
            expected = np.where(remeasured, np.float32(table.remeasured), expected)
        if nearby_surface is not None and table.nearby_surface is not None:
            expected = np.where(nearby_surface, np.float32(table.nearby_surface), expected)
        return expected

    def to_json(self) -> dict:
        """The table as plain JSON values (``load_confidence_table`` reads it back)."""
        return {
            "version": TABLE_VERSION,
            "distance_edges": self.bins.distance.tolist(),
            "gap_edges": self.bins.gap.tolist(),
            "spread_edges": self.bins.spread.tolist(),
            "fills": {
                name: {
                    "two_sided": table.two_sided.tolist(),
                    "one_sided": table.one_sided.tolist(),
                    "remeasured": table.remeasured,
                    "nearby_surface": table.nearby_surface,
                    "hidden_mae": table.hidden_mae,
                }
                for name, table in self.fills.items()
            },
        }


def load_confidence_table(path: str | Path) -> ConfidenceTable:
    """The table ``calibrate_confidence`` wrote to ``path`` (JSON), checked.

    The table holds each classical fill's expected absolute error (px) at a hole pixel, by
    bins of the pixel's ``gap`` (two-sided) or ``distance`` (one-sided) and ``spread`` (the
    module's docstring says why these), and its MAE at the calibration frames' hidden
    measurements (``hidden_mae``), the reference of a tree's level (``tree_level``).

    Args:
        path: the JSON file (the pipeline's ``models/confidence.json``), of version
            ``TABLE_VERSION``: ``distance_edges``, ``gap_edges``, ``spread_edges`` (inner bin
            edges, px, rising) and per fill ``two_sided``, ``one_sided`` (px per bin),
            ``remeasured``, ``nearby_surface`` and ``hidden_mae`` (px, or null).

    Returns:
        The ``ConfidenceTable``: ``bins``, ``fills`` (a ``FillTable`` per fill, by name) and
        ``level`` 1 (as fitted on the calibration frames); ``at_level(level)`` states its
        errors at a tree's level, ``expected_error`` gives float32 px per pixel.

    Raises:
        DepthloopError: the file is missing, not JSON, of another version (an older table is
            refused), lacks an entry or holds a bad one, or a fill's bins do not match the
            edges; the message names the file and says to rerun ``calibrate_confidence``.

    Example:
        >>> import json
        >>> import tempfile
        >>> from pathlib import Path
        >>> import numpy as np
        >>> import depthloop
        >>> from depthloop.fill.confidence import TABLE_VERSION
        >>> entry = {"two_sided": [[1.5]], "one_sided": [[3.0]], "remeasured": None,
        ...          "nearby_surface": None, "hidden_mae": 0.5}  # px, one bin each
        >>> data = {"version": TABLE_VERSION, "fills": {"background": entry}}
        >>> data |= {"distance_edges": [], "gap_edges": [], "spread_edges": []}
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     _ = Path(tmp, "confidence.json").write_text(json.dumps(data))
        ...     table = depthloop.load_confidence_table(Path(tmp, "confidence.json"))
        >>> sorted(table.fills), table.level, table.at_level(2.0).level
        (['background'], 1.0, 2.0)
        >>> codes = np.array([[257, 0, 513]], np.uint16)  # a hole between two measurements
        >>> depthloop.classical_filler("background", table).fill(codes).confidence
        array([[1. , 0.4, 1. ]], dtype=float32)
    """
    path = Path(path)
    fix = "run dvc repro calibrate_confidence (or pass the table it writes)"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise file_error(path, f"missing; {fix}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise file_error(path, f"not a JSON confidence table ({error}); {fix}") from None
    if not isinstance(data, dict) or data.get("version") != TABLE_VERSION:
        found = data.get("version") if isinstance(data, dict) else type(data).__name__
        raise file_error(
            path, f"expected a confidence table version {TABLE_VERSION}, found {found}; {fix}"
        )
    try:
        bins = Bins(
            *(np.asarray(data[f"{key}_edges"], np.float64) for key in ("distance", "gap", "spread"))
        )
        fills = {
            name: FillTable(
                np.asarray(entry["two_sided"], np.float64),
                np.asarray(entry["one_sided"], np.float64),
                None if entry["remeasured"] is None else float(entry["remeasured"]),
                None if entry["nearby_surface"] is None else float(entry["nearby_surface"]),
                None if entry["hidden_mae"] is None else float(entry["hidden_mae"]),
            )
            for name, entry in data["fills"].items()
        }
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise file_error(
            path, f"a confidence table with a missing or bad entry ({error}); {fix}"
        ) from None
    for name, table in fills.items():
        shapes = (table.two_sided.shape, table.one_sided.shape)
        if shapes != (bins.two_sided_shape, bins.one_sided_shape):
            raise file_error(
                path,
                f"fill {name}: bins {shapes[0]} / {shapes[1]} do not match the edges "
                f"({bins.two_sided_shape} / {bins.one_sided_shape}); {fix}",
            )
    return ConfidenceTable(bins, fills)


@dataclass
class ErrorSums:
    """Running sums of |error| (px) and pixel counts per bin of one fill, over frames."""

    two_sided: np.ndarray
    two_sided_count: np.ndarray
    one_sided: np.ndarray
    one_sided_count: np.ndarray
    remeasured: float = 0.0
    remeasured_count: int = 0
    nearby_surface: float = 0.0
    nearby_surface_count: int = 0

    @classmethod
    def empty(cls, bins: Bins) -> ErrorSums:
        two, one = np.zeros(bins.two_sided_shape), np.zeros(bins.one_sided_shape)
        return cls(two, two.copy(), one, one.copy())

    def add(
        self,
        features: HoleFeatures,
        error: np.ndarray,
        scored: np.ndarray,
        bins: Bins,
        remeasured: np.ndarray | None = None,
        nearby_surface: np.ndarray | None = None,
    ) -> None:
        """Add the |error| (px) of the ``scored`` pixels (bool: holes with ground truth) of one
        frame, binned by ``features``; ``remeasured`` pixels to the matcher's sum,
        ``nearby_surface`` ones to theirs."""
        if remeasured is not None:
            again = scored & remeasured
            self.remeasured += float(error[again].sum())
            self.remeasured_count += int(again.sum())
            scored = scored & ~remeasured
        if nearby_surface is not None:
            other = scored & nearby_surface
            self.nearby_surface += float(error[other].sum())
            self.nearby_surface_count += int(other.sum())
            scored = scored & ~nearby_surface
        binned = error[scored].astype(np.float64)
        one, row, column = (index[scored] for index in bins.index(features))
        for sums, counts, kind in (
            (self.one_sided, self.one_sided_count, one),
            (self.two_sided, self.two_sided_count, ~one),
        ):
            np.add.at(sums, (row[kind], column[kind]), binned[kind])
            np.add.at(counts, (row[kind], column[kind]), 1)


def _bin_means(sums: np.ndarray, counts: np.ndarray, overall: float, min_pixels: int) -> np.ndarray:
    """Each bin's mean, a short bin its row's (over every column), a short row ``overall``."""
    row_count, row_sum = counts.sum(axis=1), sums.sum(axis=1)
    row_mean = np.where(row_count >= min_pixels, row_sum / np.maximum(row_count, 1), overall)
    return np.where(counts >= min_pixels, sums / np.maximum(counts, 1), row_mean[:, None])


def fit_table(
    sums: dict[str, ErrorSums],
    bins: Bins,
    min_pixels: int,
    hidden_mae: dict[str, float] | None = None,
) -> ConfidenceTable:
    """The table of mean |error| per bin from ``sums`` (see the module doc for bins
    with fewer than ``min_pixels`` pixels), with each fill's ``hidden_mae`` where given."""
    fills = {}
    for name, total in sums.items():
        count = total.two_sided_count.sum() + total.one_sided_count.sum()
        overall = (total.two_sided.sum() + total.one_sided.sum()) / max(count, 1)
        two_sided = _bin_means(total.two_sided, total.two_sided_count, overall, min_pixels)
        one_sided = _bin_means(total.one_sided, total.one_sided_count, overall, min_pixels)
        remeasured = total.remeasured / total.remeasured_count if total.remeasured_count else None
        seen = total.nearby_surface_count
        nearby_surface = total.nearby_surface / seen if seen >= min_pixels else None
        hidden = None if hidden_mae is None else hidden_mae.get(name)
        fills[name] = FillTable(two_sided, one_sided, remeasured, nearby_surface, hidden)
    return ConfidenceTable(bins, fills)


def confidence_from_scale(scale_px: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] of a Laplace scale b (the expected |error| in px): 1 / (1 + b)."""
    return (np.float32(1.0) / (np.float32(1.0) + scale_px)).astype(np.float32)


def scale_from_confidence(confidence: np.ndarray) -> np.ndarray:
    """The expected |error| b in px that a confidence 1 / (1 + b) stands for."""
    return (np.float32(1.0) / np.maximum(confidence, np.float32(1e-6)) - 1).astype(np.float32)
