"""The expected absolute error of a classical fill, per filled pixel: a calibrated lookup table.

A classical fill gives no error of its own, but every one of them fills a hole from the same
evidence, and its error follows a few facts about the hole pixel that any fill can see:

- ``distance``: how far the pixel lies from the nearest measurement (px): far from every
  measurement, any fill guesses;
- ``gap``: how far apart the disparities of its nearest measured neighbours left and right on
  its row are (px): where both sides agree the hole is most likely one surface and every fill
  is close; across a depth jump a fill must pick a surface, and a wrong pick costs the gap;
  a pixel with a measurement on one side only (the left-border band, a row's end) is a class of
  its own, by distance only;
- for a stereo fill, whether the pixel was matched again from the right view
  (``depthloop.fill.stereo.remeasure_band``): then it holds a matcher's disparity, with a
  matcher's error.

The features and the errors are in px, as measured. Dividing them by a disparity unit of the
frame (its median measured disparity) would let one table serve every resolution and rig in
principle; fitted on the domain-randomised frames it stated 3.6-5x the error made on the real
frames of ``evaluate_real`` (in px: 1.2-1.7x), so the table stays in px, with bins that rise
by doubling: wider frames land in its last bins. ``fit_table`` makes the table from pooled
errors on frames with ground truth that no model trains on (stage ``calibrate_confidence``):
each bin holds the mean |error| of its pixels, so the mean expected error over the calibration
pixels is their MAE; a bin with fewer than ``min_pixels`` pixels takes its distance row's
value (the fill's whole mean where the row is short too).
``expected_error`` reads it back; the confidence is ``1 / (1 + b)``, the guided filler's
encoding (``depthloop.network.guided_encoding.confidence_from_scale``), 1 at measured pixels.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from depthloop.classical import line_sides
from depthloop.errors import file_error

TABLE_VERSION = 1  # bumped when the JSON layout changes; an older table is refused


@dataclass(frozen=True)
class HoleFeatures:
    """What every classical fill sees of its hole pixels: float32 arrays (H, W) in px,
    meaningful at holes: ``distance`` to the nearest measurement, ``gap`` between the row's
    measured neighbours (NaN with a side missing)."""

    distance: np.ndarray
    gap: np.ndarray


def hole_features(disparity: np.ndarray, valid: np.ndarray) -> HoleFeatures:
    """``HoleFeatures`` of the map ``disparity`` (float32 px) / ``valid`` (bool, at least one
    pixel) a fill completes."""
    # Euclidean distance (px) of every hole to the nearest measured pixel (0 on measurements)
    distance = cv2.distanceTransform((~valid).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
    _, before, _, after = line_sides(disparity, valid, axis=1)
    gap = np.abs(before - after)  # NaN where a side has no measurement
    return HoleFeatures(distance, gap)


@dataclass(frozen=True)
class FillTable:
    """One fill's expected |error| (px) by bin: ``two_sided[distance bin, gap bin]``,
    ``one_sided[distance bin]``, and ``remeasured`` (a matcher's error; None for a fill that
    matches nothing again)."""

    two_sided: np.ndarray  # float64 (distance bins, gap bins)
    one_sided: np.ndarray  # float64 (distance bins,)
    remeasured: float | None = None


@dataclass(frozen=True)
class ConfidenceTable:
    """The bins (``distance_edges``, ``gap_edges``: inner edges of ``distance`` and ``gap``,
    px) and a ``FillTable`` per classical fill, by name."""

    distance_edges: np.ndarray
    gap_edges: np.ndarray
    fills: dict[str, FillTable]

    def expected_error(
        self, name: str, features: HoleFeatures, remeasured: np.ndarray | None = None
    ) -> np.ndarray:
        """Expected |error| (float32 px, shape of the features) of fill ``name``: the table's
        value for each pixel's bins; ``remeasured`` (bool) pixels take the fill's matcher
        error."""
        table = self.fills[name]
        row = np.digitize(features.distance, self.distance_edges)
        gap = np.nan_to_num(features.gap, nan=0.0)
        column = np.digitize(gap, self.gap_edges)
        binned = np.where(
            np.isnan(features.gap), table.one_sided[row], table.two_sided[row, column]
        )
        expected = binned.astype(np.float32)
        if remeasured is not None and table.remeasured is not None:
            expected = np.where(remeasured, np.float32(table.remeasured), expected)
        return expected

    def to_json(self) -> dict:
        """The table as plain JSON values (``load_confidence_table`` reads it back)."""
        return {
            "version": TABLE_VERSION,
            "distance_edges": self.distance_edges.tolist(),
            "gap_edges": self.gap_edges.tolist(),
            "fills": {
                name: {
                    "two_sided": table.two_sided.tolist(),
                    "one_sided": table.one_sided.tolist(),
                    "remeasured": table.remeasured,
                }
                for name, table in self.fills.items()
            },
        }


def load_confidence_table(path: str | Path) -> ConfidenceTable:
    """The table ``calibrate_confidence`` wrote to ``path`` (JSON), checked."""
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
        distance_edges = np.asarray(data["distance_edges"], np.float64)
        gap_edges = np.asarray(data["gap_edges"], np.float64)
        fills = {
            name: FillTable(
                np.asarray(entry["two_sided"], np.float64),
                np.asarray(entry["one_sided"], np.float64),
                None if entry["remeasured"] is None else float(entry["remeasured"]),
            )
            for name, entry in data["fills"].items()
        }
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise file_error(
            path, f"a confidence table with a missing or bad entry ({error}); {fix}"
        ) from None
    shape = (distance_edges.size + 1, gap_edges.size + 1)
    for name, table in fills.items():
        if table.two_sided.shape != shape or table.one_sided.shape != shape[:1]:
            raise file_error(
                path,
                f"fill {name}: bins {table.two_sided.shape} / {table.one_sided.shape} do not "
                f"match the edges ({shape}); {fix}",
            )
    return ConfidenceTable(distance_edges, gap_edges, fills)


@dataclass
class ErrorSums:
    """Running sums of |error| (px) and pixel counts per bin of one fill, over frames."""

    two_sided: np.ndarray
    two_sided_count: np.ndarray
    one_sided: np.ndarray
    one_sided_count: np.ndarray
    remeasured: float = 0.0
    remeasured_count: int = 0

    @classmethod
    def empty(cls, distance_edges: np.ndarray, gap_edges: np.ndarray) -> ErrorSums:
        shape = (distance_edges.size + 1, gap_edges.size + 1)
        return cls(np.zeros(shape), np.zeros(shape), np.zeros(shape[0]), np.zeros(shape[0]))

    def add(
        self,
        features: HoleFeatures,
        error: np.ndarray,
        scored: np.ndarray,
        distance_edges: np.ndarray,
        gap_edges: np.ndarray,
        remeasured: np.ndarray | None = None,
    ) -> None:
        """Add the |error| (px) of the ``scored`` pixels (bool: holes with ground truth) of one
        frame, binned by ``features``; ``remeasured`` pixels to the matcher's sum."""
        if remeasured is not None:
            again = scored & remeasured
            self.remeasured += float(error[again].sum())
            self.remeasured_count += int(again.sum())
            scored = scored & ~remeasured
        binned = error[scored].astype(np.float64)
        row = np.digitize(features.distance[scored], distance_edges)
        gap = features.gap[scored]
        one = np.isnan(gap)
        column = np.digitize(np.nan_to_num(gap, nan=0.0), gap_edges)
        np.add.at(self.one_sided, row[one], binned[one])
        np.add.at(self.one_sided_count, row[one], 1)
        np.add.at(self.two_sided, (row[~one], column[~one]), binned[~one])
        np.add.at(self.two_sided_count, (row[~one], column[~one]), 1)


def fit_table(
    sums: dict[str, ErrorSums],
    distance_edges: np.ndarray,
    gap_edges: np.ndarray,
    min_pixels: int,
) -> ConfidenceTable:
    """The table of mean |error| per bin from ``sums`` (see the module doc for bins
    with fewer than ``min_pixels`` pixels)."""
    fills = {}
    for name, total in sums.items():
        count = total.two_sided_count.sum() + total.one_sided_count.sum()
        overall = (total.two_sided.sum() + total.one_sided.sum()) / max(count, 1)
        # each distance row over every gap (and the one-sided pixels): a short bin's fallback
        row_count = total.two_sided_count.sum(axis=1) + total.one_sided_count
        row_sum = total.two_sided.sum(axis=1) + total.one_sided
        row_mean = np.where(row_count >= min_pixels, row_sum / np.maximum(row_count, 1), overall)
        two_sided = np.where(
            total.two_sided_count >= min_pixels,
            total.two_sided / np.maximum(total.two_sided_count, 1),
            row_mean[:, None],
        )
        one_sided = np.where(
            total.one_sided_count >= min_pixels,
            total.one_sided / np.maximum(total.one_sided_count, 1),
            row_mean,
        )
        remeasured = total.remeasured / total.remeasured_count if total.remeasured_count else None
        fills[name] = FillTable(two_sided, one_sided, remeasured)
    return ConfidenceTable(np.asarray(distance_edges), np.asarray(gap_edges), fills)
