"""The guided filler with the classical fills' table (``depthloop.fill.confidence``): its
confidence calibrated by the table, and the gated guided fill.

Both fills state an expected absolute error per hole pixel: the guided filler its Laplace scale,
learned on our renders; the default fill the calibrated table, fitted on frames no model trains
on. Where the frames look like the renders the network learned from, its scale is about its
error; on frames unlike them it is not (too sure on the randomised frames, too unsure on the
real frames of ``evaluate_real``), while the table's, in px, stays nearer (``docs/results.md``
has each filler's mean b / MAE on every set).

- **The calibrated confidence** (``table_finish``, the guided filler given a table): the
  geometric mean of the two expected errors at each hole, ``sqrt(b_network * b_table)``, the
  mean of the two log scales. The guided value is a mixture of the classical fills the table
  bins by their spread, so the table's error at the pixel is a prior for the filler's own. On
  every scored set the mean ranked the errors better than the network's scale when it was
  chosen, and better than the table alone on the test split and the real frames
  (docs/history.md). Nothing is fitted for it. At the fixed holes
  (occlusion-like, and another surface nearby the right view shows), where the guided fill is the
  default's own value (``depthloop.learned.guided.fixed_at_holes``), it is the table's alone.
- **The gated fill** (``table_finish`` with ``gated``): at each hole the guided filler's
  value or the default fill's, whichever claims the lower expected error, the two compared as
  they are (the same choice as comparing the calibrated error with the table's); no threshold
  is fitted. Where the network's scale grows, the default's value is kept. The confidence is
  the chosen claim's: ``1 / (1 + b)`` with ``b`` the smaller expected error; at the fixed
  holes, where both values are the default's, the table's.

At a tree's level (``depthloop.fill.level``: ``ConfidenceTable.at_level``) every error the
table states is the fitted one times the level: the calibrated confidence is the geometric mean
with that, and a gated hole that keeps the default states it. The gate itself compares the
fitted error with the network's, which is at no tree's level either, so the values of both
fills are the same at every level.

The default is ``stereo_background`` when the right view is given (the guided filler matched
the band again already, so it is the background fill of the map it completes, with another
surface nearby where the right view shows one) and ``background`` without one; in both cases
it is that fill's exact value. Pixels the guided
filler matched again from the right view count as measured (confidence 1) in both.
``docs/results.md`` has both fills against the default on every set.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from depthloop.fill.classical import fill_background
from depthloop.fill.confidence import (
    ConfidenceTable,
    candidate_spread,
    confidence_from_scale,
    hole_features_at,
    scale_from_confidence,
)
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.learned.guided import (
    guided_finish,
    guided_prepare,
    hole_pixels,
    took_nearby_surface,
)
from depthloop.network.checkpoint import LoadedModel

# the default fill the gate keeps, by whether the right view was given: both are the background
# fill of the map the guided filler completed (its band matched again, or as it is)
GATE_DEFAULT = {True: "stereo_background", False: "background"}


def gate_fills(
    guided: np.ndarray,
    guided_confidence: np.ndarray,
    default: np.ndarray,
    default_expected: np.ndarray,
    holes: np.ndarray,
    default_stated: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(codes, confidence) taking, at each of the ``holes`` (flat indices), the guided fill
    (uint16 codes, float32 confidence, whole frame) or the default (float32 px and its
    expected |error| px, at the holes), whichever expects the lower error (a tie keeps the
    guided fill); where the default is taken its confidence states ``default_stated`` (px, at
    the holes: its error at the tree's level) where given, else ``default_expected``. Every
    other pixel keeps the guided fill's code and confidence."""
    guided_expected = scale_from_confidence(guided_confidence.ravel()[holes])
    take_default = default_expected < guided_expected
    codes = guided.copy()
    confidence = guided_confidence.copy()
    chosen = holes[take_default]
    codes.ravel()[chosen] = encode_disparity(default[take_default])
    stated = default_expected if default_stated is None else default_stated
    confidence.ravel()[chosen] = confidence_from_scale(stated[take_default])
    return codes, confidence


def default_expected_error(
    table: ConfidenceTable,
    disparity: np.ndarray,
    valid: np.ndarray,
    holes: np.ndarray,
    candidates: np.ndarray,
    with_right: bool,
    nearby_surface: np.ndarray | None = None,
) -> np.ndarray:
    """The expected |error| (px) ``table`` holds for the default fill (``GATE_DEFAULT``) as
    fitted (``fitted_error``: the tree's level is applied by the caller, where it states an
    error) at the ``holes`` (flat indices, raster order) of the map the guided filler completes
    (``disparity`` / ``valid``), its spread from the candidate fills the filler computed there
    ((len(CANDIDATES), N)), the ``nearby_surface`` holes (bool (N,)) at the table's error there;
    the table is read at the holes only (``hole_features_at``)."""
    features = hole_features_at(disparity, valid, holes, candidate_spread(candidates))
    return table.fitted_error(GATE_DEFAULT[with_right], features, nearby_surface=nearby_surface)


def table_finish(
    loaded: LoadedModel,
    network: Callable[[np.ndarray], np.ndarray],
    table: ConfidenceTable,
    gated: bool,
    codes: np.ndarray,
    x: np.ndarray,
    candidates: np.ndarray,
    scale: float,
    fixed: np.ndarray,
    with_right: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """``guided_finish`` on ``table_prepare``'s input, with the expected error ``table`` states
    for the default fill of the same map (``GATE_DEFAULT``) at its holes: with ``gated``,
    ``gate_fills`` against that fill; otherwise the guided fill with its confidence at the
    holes calibrated, the geometric mean of the network's expected error and the table's."""
    guided, confidence = guided_finish(loaded, network, codes, x, candidates, scale, fixed)
    # the map the guided filler completed: the input's, its band matched again with the right
    # view (those codes decode to SGBM's 1/16 px exactly, as the stereo fill holds them)
    disparity, valid = decode_disparity(codes)
    holes = hole_pixels(codes)
    nearby_surface = took_nearby_surface(fixed, candidates)
    expected = default_expected_error(
        table, disparity, valid, holes, candidates, with_right, nearby_surface
    )
    # what the table states on this tree: its fitted error at the tree's level (the gate
    # compares the fitted one with the network's, which knows no tree's level either)
    stated = expected * np.float32(table.level) if table.level != 1.0 else expected
    # at the fixed holes (``fixed_at_holes``: occlusion-like, and another surface nearby) the
    # guided fill is the default's own value: it states the table's expected error there,
    # calibrated or gated
    default_there = ~np.isnan(fixed)
    if gated:
        # at the fixed holes both values are the default's: equal claims, the guided one kept
        confidence.ravel()[holes[default_there]] = confidence_from_scale(expected[default_there])
        # the background fill itself, not the filler's background candidate: in rows with no
        # measurement the candidate holds OpenCV's nearest measurement, the fill the exact one
        default = fill_background(disparity, valid).ravel()[holes]
        default[default_there] = fixed[default_there]
        gated_codes, gated_confidence = gate_fills(
            guided, confidence, default, expected, holes, stated
        )
        gated_confidence.ravel()[holes[default_there]] = confidence_from_scale(
            stated[default_there]
        )
        return gated_codes, gated_confidence
    own = scale_from_confidence(confidence.ravel()[holes])
    calibrated = np.sqrt(own * stated)
    calibrated[default_there] = stated[default_there]
    confidence.ravel()[holes] = confidence_from_scale(calibrated)
    return guided, confidence


def table_prepare(
    codes: np.ndarray, rgb: np.ndarray, right: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, bool]:
    """``guided_prepare`` (the band matched again with the ``right`` view), and whether the
    right view was given: which default the table is read for."""
    return (*guided_prepare(codes, rgb, right), right is not None)
