"""Lighting, shading of a Z-buffer, the ego-vehicle hood and the sensor (exposure, blur, noise)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from depthloop.data.synthetic.raycast import ray_directions
from depthloop.data.synthetic.textures import N_PARAMS, material_albedo, mix
from depthloop.io.cityscapes import Camera

MIN_GRAZING_COSINE = 0.02  # ray slope floor: caps the footprint at grazing angles (far road)
VERTICAL_UNDERSAMPLING = 4.0  # vertical detail may be this much finer than a pixel row
SUN_ELEVATION_DEG = (12.0, 60.0)
AMBIENT = (0.30, 0.55)
EXPOSURE = (0.85, 1.25)
SENSOR_BLUR_SIGMA_PX = 0.5  # optics: a slight Gaussian blur on both views
SENSOR_NOISE_SIGMA = (0.6, 1.6)  # read noise, 8-bit levels, independent per view
GAMMA = 2.2
HOOD_HEIGHT_FRACTION = 0.15  # ego-vehicle hood: bottom 15 % of the image at its centre ...
HOOD_CURVE_FRACTION = 0.07  # ... curving down by 7 % of the height towards the sides


@dataclass(frozen=True)
class Lighting:
    sun: np.ndarray  # unit vector towards the sun (X, Y down, Z)
    sun_color: np.ndarray
    ambient: np.ndarray
    exposure: float
    sky_horizon: np.ndarray
    sky_zenith: np.ndarray
    hood_color: np.ndarray


def random_lighting(rng: np.random.Generator) -> Lighting:
    """Sun direction and colour, ambient light, exposure, sky and hood colours."""
    elevation = np.radians(rng.uniform(*SUN_ELEVATION_DEG))
    azimuth = rng.uniform(0, 2 * np.pi)
    sun = np.array(
        [
            np.cos(elevation) * np.sin(azimuth),
            -np.sin(elevation),
            np.cos(elevation) * np.cos(azimuth),
        ]
    )
    warmth = rng.uniform(0.0, 0.25)
    return Lighting(
        sun=sun,
        sun_color=rng.uniform(0.7, 1.1) * np.array([1.0, 1 - warmth / 2, 1 - warmth]),
        ambient=rng.uniform(*AMBIENT) * np.array([0.9, 0.95, 1.05]),
        exposure=rng.uniform(*EXPOSURE),
        sky_horizon=rng.uniform([0.65, 0.7, 0.75], [0.9, 0.92, 0.95]),
        sky_zenith=rng.uniform([0.15, 0.3, 0.55], [0.45, 0.6, 0.9]),
        hood_color=rng.uniform(0.02, 0.3) * rng.uniform(0.6, 1.0, 3),
    )


def ego_vehicle_mask(width: int, height: int) -> np.ndarray:
    """Bool (H, W) mask of the ego vehicle's hood at the bottom of the image."""
    x = (np.arange(width) - (width - 1) / 2) / (width / 2)
    top = height * (1 - HOOD_HEIGHT_FRACTION + HOOD_CURVE_FRACTION * x**2)
    return np.arange(height)[:, None] >= top[None, :]


def _footprint(axis, z, dx, dy, camera: Camera) -> np.ndarray:
    """Metres of surface per pixel for texture filtering: horizontal step, vertical step / 4.

    Horizontal detail must be resolved for the two views to agree; vertically both views
    sample the same surface rows (the rig is rectified), so some undersampling there is harmless
    and keeps the road's texture up to a grazing distance.
    """
    with np.errstate(divide="ignore"):
        slope_x = np.maximum(np.abs(dx), MIN_GRAZING_COSINE)
        slope_y = np.maximum(np.abs(dy), MIN_GRAZING_COSINE)
        along_u = np.where(axis == 0, z * np.hypot(1, dy) / (slope_x * camera.fx), z / camera.fx)
        along_v = np.where(axis == 1, z * np.hypot(1, dx) / (slope_y * camera.fy), z / camera.fy)
    return np.maximum(along_u, along_v / VERTICAL_UNDERSAMPLING)


def shade(quads, depth, index, camera: Camera, origin_x: float, light: Lighting) -> np.ndarray:
    """Linear radiance (H, W, 3) of one view from its Z-buffer."""
    height, width = depth.shape
    dx, dy = ray_directions(camera, width, height)
    axis = np.array([q.axis for q in quads])
    lo = np.array([q.lo for q in quads])
    hi = np.array([q.hi for q in quads])
    material = np.array([q.material for q in quads])
    colors = np.array([q.color for q in quads])
    params = np.array([(q.params + (0.0,) * N_PARAMS)[:N_PARAMS] for q in quads])
    normals = np.zeros((len(quads), 3))
    to_camera = np.array([[-q.coord + origin_x, -q.coord, -q.coord][q.axis] for q in quads])
    normals[np.arange(len(quads)), axis] = np.sign(to_camera)  # faces the cameras
    lambert = np.clip(normals @ light.sun, 0, None)
    irradiance = light.ambient + lambert[:, None] * light.sun_color

    # Sky: a vertical gradient by ray elevation, identical in both views (textureless).
    elevation = np.clip(-dy / np.hypot(dy, 1.0) * 2.5, 0, 1)
    sky = mix(light.sky_horizon, light.sky_zenith, elevation[:, None])
    radiance = np.broadcast_to(sky[:, None, :], (height, width, 3)).copy()

    rows, cols = np.nonzero(index >= 0)
    iq = index[rows, cols]
    z = depth[rows, cols]
    x, y = origin_x + z * dx[cols], z * dy[rows]
    a = axis[iq]
    s = np.where(a == 0, z - lo[iq, 1], x - lo[iq, 0])
    top_y = np.where(a == 0, hi[iq, 0], hi[iq, 1])
    t = np.where(a == 1, z - lo[iq, 1], top_y - y)
    extent = hi[iq] - lo[iq]
    extent = np.where((a == 0)[:, None], extent[:, ::-1], extent)  # (along s, along t)
    footprint = _footprint(a, z, dx[cols], dy[rows], camera)
    albedo = np.zeros((len(z), 3))
    for m in np.unique(material[iq]):
        sel = material[iq] == m
        q_sel = iq[sel]
        seeds = np.array([quads[i].seed for i in q_sel])
        for seed in np.unique(seeds):  # one texture seed per object
            pick = np.flatnonzero(sel)[seeds == seed]
            qs = iq[pick]
            albedo[pick] = material_albedo(
                int(m),
                s[pick],
                t[pick],
                footprint[pick],
                colors[qs],
                params[qs],
                extent[pick],
                int(seed),
            )
    radiance[rows, cols] = albedo * irradiance[iq]
    return radiance


def hood_radiance(width: int, height: int, light: Lighting) -> np.ndarray:
    """Linear radiance (H, W, 3) of the hood: dark paint with a soft highlight band."""
    v = np.linspace(0, 1, height)[:, None]
    u = np.linspace(-1, 1, width)[None, :]
    highlight = 0.5 * np.exp(-(((v - 0.9) * 12) ** 2)) * (1 - 0.5 * u**2)
    return light.hood_color * (1 + highlight)[..., None] + 0.02


def to_image(radiance: np.ndarray, light: Lighting, noise_sigma: float, rng) -> np.ndarray:
    """Expose, gamma-encode, blur (optics) and add read noise: uint8 RGB."""
    encoded = 255 * np.clip(radiance * light.exposure, 0, 1) ** (1 / GAMMA)
    blurred = cv2.GaussianBlur(encoded.astype(np.float32), (0, 0), SENSOR_BLUR_SIGMA_PX)
    noisy = blurred + rng.normal(0, noise_sigma, blurred.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
