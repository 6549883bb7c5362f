"""What the loop U-Net (RGB) and the completion U-Net (measured disparity / scale and its
mask, optionally RGB) read: their input encodings and channel counts.

Both the datasets (training) and the fillers (inference) build their inputs here, so a network
sees the same numbers in either. The guided filler's encoding is ``depthloop.learned.encoding``.
"""

from __future__ import annotations

import numpy as np

from depthloop.io.cityscapes import decode_disparity

RGB_CHANNELS = 3
COMPLETION_CHANNELS = 2  # disparity / scale, validity mask


def rgb_input(rgb: np.ndarray) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> float32 (3, H, W) in [0, 1]."""
    return np.ascontiguousarray(rgb.transpose(2, 0, 1), dtype=np.float32) / np.float32(255.0)


def completion_input(
    codes: np.ndarray, target_scale: float, rgb: np.ndarray | None = None
) -> np.ndarray:
    """Disparity codes with holes -> float32 (2, H, W): disparity / scale and the mask (+ RGB)."""
    disparity, valid = decode_disparity(codes)
    channels: list[np.ndarray] = [disparity / np.float32(target_scale), valid.astype(np.float32)]
    stacked = np.stack(channels)
    if rgb is not None:
        stacked = np.concatenate([stacked, rgb_input(rgb)])
    return stacked


def input_channels(model_input: str, use_rgb: bool = False) -> int:
    """Channel count of a model input kind ('rgb' or 'completion')."""
    if model_input == "rgb":
        return RGB_CHANNELS
    return COMPLETION_CHANNELS + (RGB_CHANNELS if use_rgb else 0)
