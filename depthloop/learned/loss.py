"""The guided filler's objective: a Laplace negative log-likelihood, plus a photometric term.

The NLL ``|d - y| / b + log b`` is L1-like in the disparity and makes ``b`` a calibrated scale
(the expected absolute error). The photometric term warps the right view by the filled
disparity and compares it with the left view on the true holes, where no measurement exists;
pixels occluded in the right view or warped out of it are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from depthloop.learned.encoding import guided_prediction
from depthloop.training.trainer import TrainConfig

SSIM_WEIGHT = 0.85  # photometric error: 0.85 SSIM + 0.15 L1, as in monodepth2
SSIM_C1, SSIM_C2 = 0.01**2, 0.03**2
OCCLUSION_TOLERANCE_PX = 0.5  # a nearer pixel to the right must clear the ray by this much


def guided_train_config(
    epochs: int, batch_size: int, lr: float, seed: int, num_workers: int, device: str
) -> TrainConfig:
    """The TrainConfig of a guided filler's training (``train_guided`` and ``adapt``): the
    Laplace objective in per-frame units (scale 1), on a one-cycle schedule (the residual
    starts near the answer, and a warm-up to a high rate then annealing gets the most out of
    a short run)."""
    return TrainConfig(
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        loss="laplace",  # GuidedObjective's; recorded for the resume key only
        seed=seed,
        target_scale=1.0,
        num_workers=num_workers,
        device=device,
        schedule="one_cycle",
    )


def laplace_nll(
    disparity: torch.Tensor, log_scale: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Mean over ``mask`` of the Laplace NLL of ``target`` (constant log 2 dropped)."""
    nll = (disparity - target).abs() * torch.exp(-log_scale) + log_scale
    weight = mask.to(nll.dtype)
    return (nll * weight).sum() / weight.sum().clamp_min(1.0)


def ssim_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 over 3x3 windows, per pixel and channel, in [0, 1]."""
    mu_a, mu_b = F.avg_pool2d(a, 3, 1, 1), F.avg_pool2d(b, 3, 1, 1)
    var_a = F.avg_pool2d(a * a, 3, 1, 1) - mu_a**2
    var_b = F.avg_pool2d(b * b, 3, 1, 1) - mu_b**2
    covariance = F.avg_pool2d(a * b, 3, 1, 1) - mu_a * mu_b
    ssim = ((2 * mu_a * mu_b + SSIM_C1) * (2 * covariance + SSIM_C2)) / (
        (mu_a**2 + mu_b**2 + SSIM_C1) * (var_a + var_b + SSIM_C2)
    )
    return ((1 - ssim) / 2).clamp(0, 1)


def occluded_in_right_view(disparity_px: torch.Tensor) -> torch.Tensor:
    """Left pixels another, nearer left pixel hides in the right view (N, 1, H, W bool).

    Pixel x is hidden if some x + k (k > 0) has disparity >= d(x) + k: its ray to the right
    camera passes behind that surface. One vectorised comparison per offset k.
    """
    d = disparity_px.detach()
    width = d.shape[-1]
    hidden = torch.zeros_like(d, dtype=torch.bool)
    for offset in range(1, min(int(d.max().ceil().item()) + 1, width)):
        hidden[..., :-offset] |= (
            d[..., offset:] >= d[..., :-offset] + offset + OCCLUSION_TOLERANCE_PX
        )
    return hidden


def photometric_error(
    disparity_px: torch.Tensor, left: torch.Tensor, right: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Mean over ``mask`` of the SSIM + L1 error between ``left`` and the warped ``right``."""
    _, _, height, width = disparity_px.shape
    # the left pixel x sees the right image at x - d
    xs = torch.arange(width, dtype=disparity_px.dtype, device=disparity_px.device)
    xs = xs.view(1, 1, 1, width) - disparity_px
    ys = torch.arange(height, dtype=xs.dtype, device=xs.device).view(1, 1, height, 1)
    grid = torch.cat([2 * xs / (width - 1) - 1, (2 * ys / (height - 1) - 1).expand_as(xs)], 1)
    warped = F.grid_sample(
        right, grid.permute(0, 2, 3, 1), mode="bilinear", padding_mode="border", align_corners=True
    )
    error = SSIM_WEIGHT * ssim_distance(warped, left).mean(1, keepdim=True) + (1 - SSIM_WEIGHT) * (
        warped - left
    ).abs().mean(1, keepdim=True)
    usable = (mask & (xs >= 0) & ~occluded_in_right_view(disparity_px)).to(error.dtype)
    return (error * usable).sum() / usable.sum().clamp_min(1.0)


@dataclass(frozen=True)
class GuidedObjective:
    """Laplace NLL on the supervised pixels (+ ``photometric_weight`` x the photometric term)
    of the guided filler's output with residual bound ``residual_fraction``; logs the hole MAE
    in px of the supervised pixels."""

    residual_fraction: float
    photometric_weight: float = 0.0
    score_name: str = "hole_mae_px"

    def loss(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        disparity, log_scale = guided_prediction(output.float(), batch["x"], self.residual_fraction)
        loss = laplace_nll(disparity, log_scale, batch["y"], batch["valid"])
        if self.photometric_weight > 0:
            disparity_px = (disparity * batch["scale"]).clamp_min(0)
            photometric = photometric_error(
                disparity_px, batch["left"], batch["right"], batch["holes"]
            )
            loss = loss + self.photometric_weight * photometric
        return loss

    def scores(self, output: torch.Tensor, batch: dict[str, torch.Tensor]) -> list[float]:
        disparity, _ = guided_prediction(
            output.detach().float(), batch["x"], self.residual_fraction
        )
        error = ((disparity - batch["y"]).abs() * batch["scale"]).flatten(1)
        mask = batch["valid"].flatten(1).to(error.dtype)
        per_image = (error * mask).sum(1) / mask.sum(1)
        return [float(value) for value in per_image.cpu()]
