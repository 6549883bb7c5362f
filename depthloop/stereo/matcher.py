"""The measurement: OpenCV StereoSGBM on a rectified RGB pair, plus a texture test.

Holes are SGBM's own failures (uniqueness, speckle, left-right check, the left-border band)
and windows too flat to match (textureless surfaces, sky).

Two other matchers measure the real frames too (``MATCHERS``), so that no result rests on the
holes of the one the stereo fills match the band again with: OpenCV block matching
(``measure_block_matching``, a 15 px window, its own texture test) and SGBM in its full 8-path
mode (``measure_sgbm_8path``, a 9 px window, SGBM's own checks only). Each keeps the project
SGBM's uniqueness, speckle and left-right settings where OpenCV offers them, so their holes
differ in kind (window, paths, texture test), not in how strict a check is.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

# OpenCV StereoSGBM in the full 5-path mode: deterministic, not threaded.
SGBM_P1 = 4  # per channel and window pixel: small disparity changes (slanted surfaces)
SGBM_P2 = 32  # per channel and window pixel: disparity jumps (object borders)
SGBM_UNIQUENESS_PERCENT = 15  # best cost must beat the runner-up by this margin
SGBM_SPECKLE_WINDOW_PX = 60  # connected blobs smaller than this are dropped ...
SGBM_SPECKLE_RANGE_PX = 2  # ... where disparity varies within this range
SGBM_LR_MAX_DIFF_PX = 1  # left-right consistency check: drops occlusions and mismatches
SGBM_PREFILTER_CAP = 31
MIN_MEASURED_DISPARITY_PX = 0.5  # SGBM's d = 0 matches are sky/infinity: no depth, a hole
TEXTURE_DENOISE_SIGMA_PX = 1.0
TEXTURE_THRESHOLD = 2.0  # mean |d/dx| (8-bit levels) below which a window is textureless
FIXED_POINT_SCALE = 16  # OpenCV's matchers return 16 * d; -16 marks holes
# OpenCV block matching: a 15 px window (StereoBM's own default size, the usual one for BM)
BM_BLOCK_SIZE = 15
# BM's texture test: a window whose prefiltered texture sum is below this is a hole (OpenCV's
# default): BM's own textureless failures, in place of the project's texture test
BM_TEXTURE_THRESHOLD = 10
# BM's speckle range is in 1/16 px (it filters the fixed-point map): the SGBM range in px
BM_SPECKLE_RANGE = SGBM_SPECKLE_RANGE_PX * FIXED_POINT_SCALE
# SGBM in its full 8-path mode (two passes over the image, OpenCV's MODE_HH) with a 9 px
# window: other paths and another window size than the project SGBM's 5-path, 5 px match
SGBM_HH_BLOCK_SIZE = 9


def _texture(image: np.ndarray, block_size: int) -> np.ndarray:
    """Mean horizontal gradient magnitude of the denoised image over each matching window."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    denoised = cv2.GaussianBlur(
        gray, (0, 0), TEXTURE_DENOISE_SIGMA_PX
    )  # sensor noise is no texture
    gradient = np.abs(cv2.Sobel(denoised, cv2.CV_32F, 1, 0, ksize=3))  # stereo needs x-structure
    return cv2.blur(gradient, (block_size, block_size))  # averaged over the SGBM window


def measure_disparity(
    left: np.ndarray, right: np.ndarray, max_disparity: int, block_size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Match a rectified RGB pair with StereoSGBM: (disparity float32 px, bool valid)."""
    _check_arguments(max_disparity, block_size)
    disparity = sgbm_disparity(left, right, max_disparity, block_size, cv2.STEREO_SGBM_MODE_SGBM)
    valid = (disparity >= MIN_MEASURED_DISPARITY_PX) & (
        _texture(left, block_size) >= TEXTURE_THRESHOLD
    )
    return np.where(valid, disparity, 0).astype(np.float32), valid


def _check_arguments(max_disparity: int, block_size: int) -> None:
    """Raise ValueError unless the search range and window are ones OpenCV accepts."""
    if max_disparity % 16 or max_disparity <= 0:
        raise ValueError(f"max_disparity must be a positive multiple of 16, got {max_disparity}")
    if block_size % 2 == 0 or block_size < 1:
        raise ValueError(f"block_size must be odd and positive, got {block_size}")


def sgbm_disparity(
    left: np.ndarray,
    right: np.ndarray,
    max_disparity: int,
    block_size: int,
    mode: int,
    uniqueness: int = SGBM_UNIQUENESS_PERCENT,
    speckle_window: int = SGBM_SPECKLE_WINDOW_PX,
) -> np.ndarray:
    """StereoSGBM's disparity (float32 px, negative at its holes) in OpenCV mode ``mode``, with
    the project's settings (its uniqueness and speckle window may be given instead)."""
    channels = 3
    matcher = cv2.StereoSGBM.create(
        minDisparity=0,
        numDisparities=max_disparity,
        blockSize=block_size,
        P1=SGBM_P1 * channels * block_size**2,
        P2=SGBM_P2 * channels * block_size**2,
        disp12MaxDiff=SGBM_LR_MAX_DIFF_PX,
        preFilterCap=SGBM_PREFILTER_CAP,
        uniquenessRatio=uniqueness,
        speckleWindowSize=speckle_window,
        speckleRange=SGBM_SPECKLE_RANGE_PX,
        mode=mode,
    )
    # OpenCV matches BGR; the channel order only permutes the cost sum, but keep it canonical.
    fixed_point = matcher.compute(left[..., ::-1].copy(), right[..., ::-1].copy())
    return fixed_point.astype(np.float32) / FIXED_POINT_SCALE


def _measured(disparity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(disparity, valid) of a matcher's map: its holes and d = 0 (infinity) invalid, 0 there."""
    valid = disparity >= MIN_MEASURED_DISPARITY_PX
    return np.where(valid, disparity, 0).astype(np.float32), valid


def measure_sgbm_8path(
    left: np.ndarray, right: np.ndarray, max_disparity: int, block_size: int = SGBM_HH_BLOCK_SIZE
) -> tuple[np.ndarray, np.ndarray]:
    """Match a rectified RGB pair with StereoSGBM in its full 8-path mode (``MODE_HH``), with
    SGBM's own checks and no texture test: (disparity float32 px, bool valid)."""
    _check_arguments(max_disparity, block_size)
    return _measured(
        sgbm_disparity(left, right, max_disparity, block_size, cv2.STEREO_SGBM_MODE_HH)
    )


def measure_block_matching(
    left: np.ndarray, right: np.ndarray, max_disparity: int, block_size: int = BM_BLOCK_SIZE
) -> tuple[np.ndarray, np.ndarray]:
    """Match a rectified RGB pair with OpenCV block matching (StereoBM, on grey levels, with its
    own texture test): (disparity float32 px, bool valid)."""
    _check_arguments(max_disparity, block_size)
    matcher = cv2.StereoBM.create(numDisparities=max_disparity, blockSize=block_size)
    matcher.setPreFilterCap(SGBM_PREFILTER_CAP)
    matcher.setTextureThreshold(BM_TEXTURE_THRESHOLD)
    matcher.setUniquenessRatio(SGBM_UNIQUENESS_PERCENT)
    matcher.setSpeckleWindowSize(SGBM_SPECKLE_WINDOW_PX)
    matcher.setSpeckleRange(BM_SPECKLE_RANGE)
    matcher.setDisp12MaxDiff(SGBM_LR_MAX_DIFF_PX)
    grey_left, grey_right = (cv2.cvtColor(view, cv2.COLOR_RGB2GRAY) for view in (left, right))
    fixed_point = matcher.compute(grey_left, grey_right)
    return _measured(fixed_point.astype(np.float32) / FIXED_POINT_SCALE)


# (left, right, max_disparity px, the project SGBM's window) -> (disparity, valid), by the name
# the real tree's frames carry; the other two matchers keep their own windows
Matcher = Callable[[np.ndarray, np.ndarray, int, int], tuple[np.ndarray, np.ndarray]]
MATCHERS: dict[str, Matcher] = {
    "sgbm": measure_disparity,
    f"bm{BM_BLOCK_SIZE}": lambda left, right, search, _: measure_block_matching(
        left, right, search
    ),
    f"sgbm_hh{SGBM_HH_BLOCK_SIZE}": lambda left, right, search, _: measure_sgbm_8path(
        left, right, search
    ),
}
