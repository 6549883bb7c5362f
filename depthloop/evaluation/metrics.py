"""Every metric formula, once: the paper's Eq. 3 and Eq. 4, hole errors and depth metrics.

Eq. 3 (``accuracy``) and the bad-pixel threshold live in ``depthloop.accuracy``, a leaf the
training loop and prepare import too, so that an edit here reruns only the stages that score.

Disparity arrays are float32 pixels with 0 at holes, as ``cityscapes.decode_disparity`` gives.
Per-image metrics (Eq. 3, depth metrics) are averaged over images; pixel-pooled metrics
(Eq. 4, hole errors) are sums over all images divided by sums, as the paper's Eq. 4 is.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.stats import spearmanr

from depthloop.accuracy import BAD_PIXEL_PX, accuracy
from depthloop.io.cityscapes import Camera
from depthloop.stereo.holes import left_band

MAX_DEPTH_M = 80.0  # depth cap for metrics, the usual driving-benchmark range
SPARSIFICATION_FRACTIONS = np.arange(20) / 20  # shares of pixels removed: 0, 0.05, ..., 0.95
DELTA1_RATIO = 1.25  # the standard delta < 1.25 threshold
BY_KIND = "by_kind_"  # the per-kind hole counts and errors: by_kind_<name>_pixels, ...


def corrected_pixels(invalid_counts: np.ndarray, corrected_counts: np.ndarray) -> float:
    """Eq. 4: mean corrected pixels per image over mean invalid pixels per image, in %."""
    invalid = float(np.sum(invalid_counts))
    return float("nan") if invalid == 0 else 100.0 * float(np.sum(corrected_counts)) / invalid


def disparity_to_depth(disparity: np.ndarray, camera: Camera) -> np.ndarray:
    """Depth ``Z = B * fx / d`` in metres, capped at MAX_DEPTH_M (d <= 0 reads as the cap)."""
    with np.errstate(divide="ignore"):
        depth = camera.baseline * camera.fx / np.maximum(disparity.astype(np.float64), 0.0)
    return np.minimum(depth, MAX_DEPTH_M)


def depth_errors(
    predicted: np.ndarray, reference: np.ndarray, mask: np.ndarray, camera: Camera
) -> dict[str, float]:
    """AbsRel, RMSE (m) and delta < 1.25 (%) of one image over ``mask``, via the camera."""
    if not mask.any():
        return {"absrel": float("nan"), "rmse_m": float("nan"), "delta1": float("nan")}
    pred = disparity_to_depth(predicted[mask], camera)
    ref = disparity_to_depth(reference[mask], camera)
    ratio = np.maximum(pred / ref, ref / pred)
    return {
        "absrel": float(np.mean(np.abs(pred - ref) / ref)),
        "rmse_m": float(np.sqrt(np.mean((pred - ref) ** 2))),
        "delta1": 100.0 * float(np.mean(ratio < DELTA1_RATIO)),
    }


@dataclass(frozen=True)
class FrameInputs:
    """What scoring one frame needs; disparities in px with 0 at holes."""

    target: np.ndarray  # what the model was trained to reproduce (Eq. 3's P)
    predicted: np.ndarray  # the network output (Eq. 3's P^)
    measured: np.ndarray  # generation 0
    measured_valid: np.ndarray
    filled: np.ndarray  # the filled map being judged (generation k, or a baseline's fill)
    filled_valid: np.ndarray
    camera: Camera
    ground_truth: np.ndarray | None = None
    ground_truth_valid: np.ndarray | None = None
    # named masks of holes (by kind: ``depthloop.stereo.holes.kind_map``) whose hole MAE is
    # reported apart too: ``by_kind_<name>_hole_mae_px`` and ``by_kind_<name>_pct_of_holes``
    kind_masks: Mapping[str, np.ndarray] | None = None


def score_frame(inputs: FrameInputs) -> dict[str, float]:
    """Per-frame values that ``summarise`` turns into a metrics table row."""
    holes = ~inputs.measured_valid
    row = {
        "accuracy": accuracy(inputs.target, inputs.predicted),
        "measured_accuracy": accuracy(inputs.measured, inputs.predicted, inputs.measured_valid),
        "invalid_pixels": float(holes.sum()),
        "corrected": float((holes & inputs.filled_valid).sum()),
        **depth_errors(inputs.predicted, inputs.measured, inputs.measured_valid, inputs.camera),
    }
    if inputs.ground_truth is not None:
        scored = holes & inputs.ground_truth_valid
        # an unfilled hole keeps disparity 0: it counts as wrong, never as skipped
        error = np.abs(inputs.filled[scored] - inputs.ground_truth[scored]).astype(np.float64)
        filled = scored & inputs.filled_valid
        pred_depth = disparity_to_depth(inputs.filled[filled], inputs.camera)
        gt_depth = disparity_to_depth(inputs.ground_truth[filled], inputs.camera)
        band = left_band(inputs.measured_valid)[scored]
        row |= {
            "hole_pixels": float(scored.sum()),
            "band_pixels": float(band.sum()),
            "band_abs_error": float(error[band].sum()),
            "hole_abs_error": float(error.sum()),
            "hole_bad": float((error > BAD_PIXEL_PX).sum()),
            "hole_filled": float(filled.sum()),
            "hole_rel_error": float(np.sum(np.abs(pred_depth - gt_depth) / gt_depth)),
        }
        for name, kind in (inputs.kind_masks or {}).items():
            of_kind = kind[scored]
            row[f"{BY_KIND}{name}_pixels"] = float(of_kind.sum())
            row[f"{BY_KIND}{name}_abs_error"] = float(error[of_kind].sum())
    return row


def summarise(rows: list[dict[str, float]]) -> dict[str, float]:
    """Average per-image metrics and pool pixel counts over frames into one table row."""
    if not rows:
        raise ValueError("no frames to summarise")
    columns = {key: np.array([row[key] for row in rows], dtype=np.float64) for key in rows[0]}

    def mean(key: str) -> float:
        values = columns[key][np.isfinite(columns[key])]
        return float(values.mean()) if values.size else float("nan")

    def ratio(numerator: str, denominator: str, scale: float = 100.0) -> float:
        total = columns[denominator].sum()
        return float("nan") if total == 0 else scale * float(columns[numerator].sum() / total)

    summary = {
        "accuracy": mean("accuracy"),
        "corrected_pixels": corrected_pixels(columns["invalid_pixels"], columns["corrected"]),
        "measured_accuracy": mean("measured_accuracy"),
        "invalid_pixels_mean": mean("invalid_pixels"),
        "absrel": mean("absrel"),
        "rmse_m": mean("rmse_m"),
        "delta1": mean("delta1"),
    }
    if "hole_pixels" in columns:
        summary |= {
            "hole_mae_px": ratio("hole_abs_error", "hole_pixels", scale=1.0),
            "hole_bad1_pct": ratio("hole_bad", "hole_pixels"),
            "hole_absrel": ratio("hole_rel_error", "hole_filled", scale=1.0),
            "hole_unfilled_pct": 100.0 - ratio("hole_filled", "hole_pixels"),
            # the same hole MAE split by region: the left-border band, and every other hole
            "band_pct_of_holes": ratio("band_pixels", "hole_pixels"),
            "band_hole_mae_px": ratio("band_abs_error", "band_pixels", scale=1.0),
            "interior_hole_mae_px": float(
                (columns["hole_abs_error"].sum() - columns["band_abs_error"].sum())
                / max(columns["hole_pixels"].sum() - columns["band_pixels"].sum(), 1.0)
            ),
        }
        # the same by kind of hole, where the frames were scored by kind
        pixels = [key for key in columns if key.startswith(BY_KIND) and key.endswith("_pixels")]
        for kind in (key.removesuffix("_pixels") for key in pixels):
            summary[f"{kind}_pct_of_holes"] = ratio(f"{kind}_pixels", "hole_pixels")
            summary[f"{kind}_hole_mae_px"] = ratio(f"{kind}_abs_error", f"{kind}_pixels", 1.0)
    return summary


def sparsification(errors: np.ndarray, confidence: np.ndarray) -> dict[str, float]:
    """How well a per-pixel confidence ranks the absolute errors of a fill (pooled pixels).

    ``hole_mae_top50_px``: MAE of the most confident half. ``ause_px``: area under the
    sparsification error curve (Ilg et al. 2018): the mean, over removed fractions 0, 0.05, ...,
    0.95, of the MAE left after removing the least confident pixels minus the MAE left after
    removing the largest errors (the oracle). 0 is a perfect ranking.
    """
    if errors.shape != confidence.shape or errors.size == 0:
        raise ValueError(f"errors {errors.shape} and confidence {confidence.shape}: need equal, >0")
    errors = errors.astype(np.float64)
    by_confidence = errors[np.argsort(-confidence, kind="stable")]  # most confident first
    by_oracle = np.sort(errors)

    def remaining_mae(ordered: np.ndarray) -> np.ndarray:
        # MAE of the first n pixels, for every n, from a running sum
        return np.cumsum(ordered) / np.arange(1, ordered.size + 1)

    keep = np.maximum(1, np.round(errors.size * (1 - SPARSIFICATION_FRACTIONS)).astype(int)) - 1
    curve = remaining_mae(by_confidence)[keep] - remaining_mae(by_oracle)[keep]
    return {
        "hole_mae_top50_px": float(by_confidence[: max(1, errors.size // 2)].mean()),
        "ause_px": float(curve.mean()),
    }


def calibration(errors: np.ndarray, expected_errors: np.ndarray) -> dict[str, float]:
    """How well a per-pixel expected error ``b`` (px) states the absolute errors it goes with.

    ``expected_error_px``: the mean ``b`` over the pixels; ``expected_over_mae``: that mean over
    the measured MAE (1 is calibrated, 0.5 claims half the error made); ``spearman_b_error``:
    Spearman rank correlation of ``b`` and the error (how well ``b`` ranks the errors).
    """
    if errors.shape != expected_errors.shape or errors.size < 2:
        raise ValueError(
            f"errors {errors.shape} and expected errors {expected_errors.shape}: need equal, >1"
        )
    mae = float(errors.astype(np.float64).mean())
    expected = float(expected_errors.astype(np.float64).mean())
    return {
        "expected_error_px": expected,
        "expected_over_mae": expected / mae if mae > 0 else float("nan"),
        "spearman_b_error": float(spearmanr(expected_errors, errors).statistic),
    }
