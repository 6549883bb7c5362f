"""What ``depthloop measure`` does to one stereo pair: match it, then fill the matcher's holes.

The matchers are the project's (``depthloop.stereo.matcher.MATCHERS``), by the names a user
gives (``MATCHER_NAMES``): ``sgbm``, the project's 5-path StereoSGBM with its texture test (the
measurement of the embedded data and of the real frames); ``bm``, OpenCV block matching;
``sgbm8``, StereoSGBM in its full 8-path mode. The fill is the default fill of
``depthloop fill`` on the pair's own views (``stereo_background``), or the classical fill
named.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from depthloop.errors import DepthloopError
from depthloop.fill.filler import FilledFrame
from depthloop.io.cityscapes import encode_disparity
from depthloop.pipeline.fillers import make_filler
from depthloop.pipeline.frame_jobs import FrameFunction
from depthloop.stereo.matcher import BM_BLOCK_SIZE, MATCHERS, SGBM_HH_BLOCK_SIZE

# user-facing name -> the key of ``MATCHERS`` (the real frames' names carry the window size)
MATCHER_NAMES = {
    "sgbm": "sgbm",
    "bm": f"bm{BM_BLOCK_SIZE}",
    "sgbm8": f"sgbm_hh{SGBM_HH_BLOCK_SIZE}",
}
# the project SGBM's window (params.yaml synthesize.block_size: thin poles, enough texture)
BLOCK_SIZE = 5
# the search range where none is given: driving scenes at Cityscapes' and KITTI's
# resolution hold their nearest cars within it; wider ranges cost matching time in proportion
DEFAULT_MAX_DISPARITY = 128
SEARCH_STEP = 16  # OpenCV's matchers search a multiple of 16 disparities


@dataclass(frozen=True)
class MeasuredFrame(FilledFrame):
    """A filled map and the matcher's own map it was filled from (``measured``: uint16
    Cityscapes codes (H, W), 0 at the matcher's holes)."""

    measured: np.ndarray | None = None


def check_matcher(name: str, max_disparity: int) -> str:
    """The ``MATCHERS`` key of matcher ``name``, its search range checked.

    Raises:
        DepthloopError: an unknown name, or a range that is not a positive multiple of 16.
    """
    if name not in MATCHER_NAMES:
        raise DepthloopError(f"--matcher {name}: give one of {', '.join(MATCHER_NAMES)}")
    if max_disparity < SEARCH_STEP or max_disparity % SEARCH_STEP:
        raise DepthloopError(
            f"--max-disparity {max_disparity}: give a positive multiple of {SEARCH_STEP} "
            "(OpenCV's matchers search in steps of 16), e.g. 128"
        )
    return MATCHER_NAMES[name]


def measure_parts(
    matcher: str, max_disparity: int, *recipe
) -> tuple[Callable[..., tuple], Callable[[tuple], MeasuredFrame]]:
    """``(start, finish)``: ``start(None, left, right)`` matches the pair with ``matcher`` (a
    ``MATCHER_NAMES`` name) over ``max_disparity`` px and starts the fill of
    ``make_filler(*recipe)`` (its confidence too, where the recipe names a table);
    ``finish(started)`` fills and gives the ``MeasuredFrame``. In a tree, the next pair's
    ``start`` runs in a thread of its own while this one finishes (``write_jobs``)."""
    match = MATCHERS[check_matcher(matcher, max_disparity)]
    filler = make_filler(*recipe)

    def start(_codes: None, left: np.ndarray, right: np.ndarray) -> tuple:
        disparity, valid = match(left, right, max_disparity, BLOCK_SIZE)
        codes = encode_disparity(disparity, valid)
        return codes, filler.start(codes, left, right)

    def finish(started: tuple) -> MeasuredFrame:
        codes, prepared = started
        filled = filler.finish(prepared)
        return MeasuredFrame(filled.disparity, filled.confidence, filled.notes, measured=codes)

    return start, finish


def measure_function(matcher: str, max_disparity: int, *recipe) -> FrameFunction:
    """``(None, left, right) -> MeasuredFrame``: ``measure_parts``' two halves in one call."""
    start, finish = measure_parts(matcher, max_disparity, *recipe)
    return lambda codes, left, right: finish(start(codes, left, right))
