"""The measurement: OpenCV StereoSGBM on a rectified RGB pair, plus a texture test.

Holes are SGBM's own failures (uniqueness, speckle, left-right check, the left-border band)
and windows too flat to match (textureless surfaces, sky).
"""

from __future__ import annotations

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
    if max_disparity % 16 or max_disparity <= 0:
        raise ValueError(f"max_disparity must be a positive multiple of 16, got {max_disparity}")
    if block_size % 2 == 0 or block_size < 1:
        raise ValueError(f"block_size must be odd and positive, got {block_size}")
    channels = 3
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=max_disparity,
        blockSize=block_size,
        P1=SGBM_P1 * channels * block_size**2,
        P2=SGBM_P2 * channels * block_size**2,
        disp12MaxDiff=SGBM_LR_MAX_DIFF_PX,
        preFilterCap=SGBM_PREFILTER_CAP,
        uniquenessRatio=SGBM_UNIQUENESS_PERCENT,
        speckleWindowSize=SGBM_SPECKLE_WINDOW_PX,
        speckleRange=SGBM_SPECKLE_RANGE_PX,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    # OpenCV matches BGR; the channel order only permutes the cost sum, but keep it canonical.
    fixed_point = matcher.compute(left[..., ::-1].copy(), right[..., ::-1].copy())
    disparity = fixed_point.astype(np.float32) / 16  # SGBM returns 16 * d; -16 marks holes
    valid = (disparity >= MIN_MEASURED_DISPARITY_PX) & (
        _texture(left, block_size) >= TEXTURE_THRESHOLD
    )
    return np.where(valid, disparity, 0).astype(np.float32), valid
