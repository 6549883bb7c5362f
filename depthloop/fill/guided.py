"""The guided filler: measured disparity + mask + classical candidate fills + distance + RGB ->
per-pixel weights over the candidates, a bounded residual, and a Laplace scale (the expected
absolute error).

The filled value is a convex mixture of classical fills (``CANDIDATES``) plus a residual bounded
to ``residual_fraction`` of the candidates' spread at that pixel: out of its training
distribution the network can only choose among (and slightly between) classical answers, never
paint an arbitrary value. With ``residual_fraction`` 0 it is a pure per-pixel choice.

Every frame is normalised by its own disparity unit (``frame_scale``: the median measured
disparity), so the network sees the same numbers on any dataset, resolution and camera, and
runs at the frame's native resolution (it is fully convolutional). Measured pixels are copied
back bit-exact, as in every fill. Its input encoding (``guided_input``) and output head
(``guided_prediction``) live in ``depthloop.network.encodings``, shared with its dataset.
"""

from __future__ import annotations

import numpy as np
import torch

from depthloop.fill.holes import fill_holes
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.network.checkpoint import LoadedModel
from depthloop.network.guided_encoding import confidence_from_scale, guided_input, guided_prediction


def guided_result(
    codes: np.ndarray, x: np.ndarray, raw: np.ndarray, scale: float, residual_fraction: float
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's (filled codes, confidence) from its input ``x`` (GUIDED_CHANNELS, H, W) and
    the network's raw output (GUIDED_OUTPUTS, H, W), whichever runtime produced it. Measured
    pixels keep their code bit-exact and confidence 1."""
    predicted, log_scale = guided_prediction(
        torch.from_numpy(raw[None]), torch.from_numpy(x[None]), residual_fraction
    )
    predicted_px = np.maximum(predicted[0, 0].numpy() * np.float32(scale), 0)
    scale_px = np.exp(log_scale[0, 0].numpy()) * np.float32(scale)
    filled = fill_holes(codes, encode_disparity(predicted_px))
    confidence = np.where(codes > 0, np.float32(1.0), confidence_from_scale(scale_px))
    return filled, confidence.astype(np.float32)


def guided_fill(
    loaded: LoadedModel, codes: np.ndarray, rgb: np.ndarray, device: torch.device
) -> tuple[np.ndarray, np.ndarray]:
    """Fill one frame at its own resolution: (filled uint16 codes, float32 confidence)."""
    x, scale = guided_input(*decode_disparity(codes), rgb)
    batch = torch.from_numpy(x[None]).to(device)
    model = loaded.model.to(device)
    if device.type == "cpu":
        # channels_last runs the convolutions about 2x faster on CPU
        model = model.to(memory_format=torch.channels_last)
        batch = batch.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        raw = model(batch).float()[0].cpu().numpy()
    return guided_result(codes, x, raw, scale, residual_fraction_of(loaded))


def residual_fraction_of(loaded: LoadedModel) -> float:
    """The residual bound a guided checkpoint was trained with."""
    return float(loaded.extra["residual_fraction"])
