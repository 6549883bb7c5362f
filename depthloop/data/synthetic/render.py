"""The stereo render of a street scene: both views, exact disparity of the left view, occlusion.

The right view is the left view warped by the exact disparity ``d = B * fx / Z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depthloop.data.synthetic.raycast import cast
from depthloop.data.synthetic.scene import street_scene
from depthloop.data.synthetic.shading import (
    SENSOR_NOISE_SIGMA,
    ego_vehicle_mask,
    hood_radiance,
    random_lighting,
    shade,
    to_image,
)
from depthloop.io.cityscapes import Camera

OCCLUSION_TOLERANCE_PX = 0.5  # left pixel hidden in the right view when disparities differ more


@dataclass(frozen=True)
class StereoFrame:
    """One rendered stereo pair with its exact disparity (left view)."""

    left: np.ndarray  # uint8 (H, W, 3) RGB
    right: np.ndarray  # uint8 (H, W, 3) RGB
    disparity_gt: np.ndarray  # float32 (H, W) px; 0 where gt_valid is False
    gt_valid: np.ndarray  # bool (H, W): geometry hit; False on sky and the ego hood
    occluded: np.ndarray  # bool (H, W): valid left pixels whose surface the right view cannot see


def occlusion(disparity_left, disparity_right, valid_left) -> np.ndarray:
    """Valid left pixels whose point lands on a nearer surface (or off-image) in the right view."""
    height, width = disparity_left.shape
    target = np.arange(width)[None, :] - disparity_left  # column in the right view
    rows = np.broadcast_to(np.arange(height)[:, None], target.shape)
    occluded = target < 0
    for column in (np.floor(target), np.ceil(target)):  # both interpolation neighbours
        c = np.clip(column, 0, width - 1).astype(int)
        occluded |= np.abs(disparity_right[rows, c] - disparity_left) > OCCLUSION_TOLERANCE_PX
    return occluded & valid_left


def render_stereo_frame(seed: int, width: int, height: int, camera: Camera) -> StereoFrame:
    """Render one random street scene as a rectified stereo pair with exact disparity."""
    rng = np.random.default_rng(seed)
    quads = street_scene(rng, camera.baseline)
    light = random_lighting(rng)
    noise_sigma = rng.uniform(*SENSOR_NOISE_SIGMA)
    hood = ego_vehicle_mask(width, height)
    hood_light = hood_radiance(width, height, light)
    images, disparities = [], []
    for origin_x in (0.0, camera.baseline):
        depth, index = cast(quads, camera, width, height, origin_x)
        radiance = shade(quads, depth, index, camera, origin_x, light)
        radiance[hood] = hood_light[hood]  # the hood is fixed to the rig: same in both views
        images.append(to_image(radiance, light, noise_sigma, rng))
        with np.errstate(divide="ignore"):
            disparities.append(np.where(np.isfinite(depth), camera.baseline * camera.fx / depth, 0))
    gt_valid = (disparities[0] > 0) & ~hood
    disparity_gt = np.where(gt_valid, disparities[0], 0).astype(np.float32)
    occluded = occlusion(disparity_gt, disparities[1], gt_valid)
    return StereoFrame(images[0], images[1], disparity_gt, gt_valid, occluded)
