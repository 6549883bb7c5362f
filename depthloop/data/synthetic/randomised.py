"""Domain-randomised stereo scenes in the manner of FlyingThings3D (Mayer et al. 2016).

Random objects float in front of a far slanted background plane: slanted plates and boxes,
spheres, cylinders and thin bars or poles at random angles, several at random depths, hiding
each other. Surfaces carry crops of real photographs from scikit-image (random crop, scale,
rotation, colour jitter) or a plain colour (textureless: SGBM fails there); part of the
background may be a flat sky (no geometry, no ground truth). Focal length and baseline are drawn
per frame, and the scene is laid out in disparity, so every frame spans its own disparity range.

Each primitive is intersected with every pixel ray analytically (NumPy, whole image at once);
the nearest hit wins. Textures are functions of the hit point in the object's own frame, so
both views see the same surface and the right view is the left view warped by the exact
disparity ``d = B * fx / Z``. Lighting, sensor model and occlusion are the street renderer's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
import skimage.data

from depthloop.data.synthetic.raycast import ray_directions
from depthloop.data.synthetic.render import StereoFrame, occlusion
from depthloop.data.synthetic.shading import SENSOR_NOISE_SIGMA, Lighting, random_lighting, to_image
from depthloop.data.synthetic.textures import mix
from depthloop.io.cityscapes import Camera

# Real photographs shipped inside the scikit-image wheel (no download). Not stereo_motorcycle:
# that pair is a held-out test frame.
PHOTOS = (
    "astronaut",
    "brick",
    "camera",
    "cell",
    "chelsea",
    "coffee",
    "coins",
    "grass",
    "gravel",
    "hubble_deep_field",
    "immunohistochemistry",
    "moon",
    "page",
    "retina",
    "rocket",
    "text",
)
PHOTO_BLUR_TEXELS = 0.6  # photos are pre-blurred: texels finer than a pixel would alias
PHOTO_STRETCH_PERCENTILES = (1, 99)  # each photo's levels are stretched to these percentiles

# --- scene layout (screen fractions are of the image width) -----------------------------------
BOX, SPHERE, CYLINDER = range(3)
SHAPE_PROBABILITY = {  # kind -> (shape, probability)
    "plate": (BOX, 0.25),  # slanted planar patch: a thin box
    "box": (BOX, 0.2),
    "sphere": (SPHERE, 0.2),
    "cylinder": (CYLINDER, 0.15),
    "bar": (BOX, 0.1),  # thin objects at random angles
    "pole": (CYLINDER, 0.1),
}
OBJECT_SIZE_FRACTION = (0.12, 0.45)  # object extent on screen at its depth
THIN_LENGTH_FRACTION = (0.5, 1.1)  # bars and poles: long ...
THIN_WIDTH_PX = (2.0, 7.0)  # ... and a few pixels thick
PLATE_THICKNESS_FRACTION = 0.03  # of the plate's side
OBJECT_DISPARITY_FLOOR = 1.25  # objects sit at least this many times the background's disparity
BACKGROUND_SLANT = 0.6  # |d/du| + |d/dv| across the half image, as a share of its centre disparity
SKY_PROBABILITY = 0.3  # share of frames whose background ends in a sky above a tilted line
SKY_HEIGHT_FRACTION = (0.1, 0.45)  # rows the sky covers at the image centre
SKY_TILT = 0.3  # the horizon's slope (rows per column)
BACKGROUND_PLAIN_PATCH_PROBABILITY = 0.4  # a textureless patch on the background plane
PLAIN_PATCH_FRACTION = (0.2, 0.5)  # its side, as a share of the visible background width
PLAIN_NOISE = 0.02  # plain surfaces: smooth albedo variation, far below SGBM's texture threshold
TEXEL_PX = (0.6, 1.6)  # one photo texel spans this many pixels on a frontal surface
COLOUR_GAIN = (0.6, 1.4)  # per-channel jitter of a photo's colours
SATURATION = (0.0, 1.3)  # 0: grey, 1: as photographed
ALBEDO_RANGE = (0.03, 0.9)  # linear albedo after jitter
GAMMA = 2.2  # photos are sRGB-encoded; the renderer works in linear light
FACE_OFFSET_M = 7.3  # texture offset between the faces of a box (and a cylinder's caps)
CENTRAL_FRACTION = (0.25, 0.75)  # the nearest object's centre lies in this part of the image
SGBM_RANGE_STEP = 16  # StereoSGBM searches a multiple of 16 disparities


@dataclass(frozen=True)
class RandomisedRanges:
    """What a frame draws its rig and scene from (see params.yaml, section ``randomised``)."""

    fx_px: tuple[float, float]
    baseline_m: tuple[float, float]
    nearest_disparity_px: tuple[float, float]
    background_disparity_px: tuple[float, float]
    objects: tuple[int, int]
    plain_probability: float


@dataclass(frozen=True)
class Surface:
    """How a surface looks: a photo crop (``photo`` index) or a plain colour (``photo`` -1)."""

    photo: int
    texel_m: float  # metres per photo texel
    angle: float  # rotation of the photo on the surface
    offset: tuple[float, float]  # texel offset: which crop of the photo
    gain: np.ndarray  # (3,) per-channel colour gain
    saturation: float
    color: np.ndarray  # (3,) linear albedo of a plain surface


@dataclass(frozen=True)
class Primitive:
    """A box, sphere or cylinder: centre, rotation (columns: local axes), half sizes."""

    shape: int
    center: np.ndarray  # (3,) metres, left-camera frame
    rotation: np.ndarray  # (3, 3)
    half: np.ndarray  # (3,) box: half extents; sphere: (r, r, r); cylinder: (r, r, half length)
    surface: Surface


@dataclass(frozen=True)
class Background:
    """The far plane ``n . X = 1`` (n in 1/m), an optional sky and a textureless patch."""

    normal: np.ndarray  # (3,)
    sky_row: tuple[float, float]  # sky above row ``a + b * (u - u0)``; a = -inf: no sky
    plain_patch: tuple[float, float, float, float]  # (s0, s1, t0, t1) metres on the plane
    surface: Surface
    plain_color: np.ndarray


@dataclass(frozen=True)
class RandomisedFrame:
    """A rendered frame with the rig it was rendered with."""

    stereo: StereoFrame
    camera: Camera


@cache
def _photo(index: int) -> np.ndarray:
    """Photo ``PHOTOS[index]`` as linear RGB float32 (H, W, 3), pre-blurred (read-only)."""
    image = getattr(skimage.data, PHOTOS[index])()
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    image = image[..., :3].astype(np.float32)
    # contrast stretch: dark photos (hubble, retina, moon) would otherwise be near-textureless
    low, high = np.percentile(image, PHOTO_STRETCH_PERCENTILES)
    linear = np.clip((image - low) / max(high - low, 1.0), 0, 1) ** GAMMA
    blurred = cv2.GaussianBlur(linear, (0, 0), PHOTO_BLUR_TEXELS)
    blurred.setflags(write=False)
    return blurred


def _rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _surface(rng: np.random.Generator, texel_m: float, plain_probability: float) -> Surface:
    """A random photo crop (scale around ``texel_m``) or, with ``plain_probability``, a colour."""
    photo = -1 if rng.random() < plain_probability else int(rng.integers(len(PHOTOS)))
    return Surface(
        photo=photo,
        texel_m=texel_m * rng.uniform(*TEXEL_PX),
        angle=rng.uniform(0, 2 * np.pi),
        offset=(rng.uniform(0, 4096), rng.uniform(0, 4096)),
        gain=rng.uniform(*COLOUR_GAIN, 3),
        saturation=rng.uniform(*SATURATION),
        color=rng.uniform(*ALBEDO_RANGE) * rng.uniform(0.5, 1.0, 3),
    )


def _mirror(coord: np.ndarray, size: int) -> np.ndarray:
    """Fold texel coordinates into [0, size - 1] by mirrored tiling (continuous, no seams)."""
    period = 2 * (size - 1)
    folded = np.mod(coord, period)
    return (size - 1) - np.abs(folded - (size - 1))


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sample ``image`` (H, W, C) at float texel coordinates inside it: (N, C) float64."""
    x0 = np.minimum(np.floor(x).astype(np.int64), image.shape[1] - 2)
    y0 = np.minimum(np.floor(y).astype(np.int64), image.shape[0] - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = mix(image[y0, x0].astype(np.float64), image[y0, x0 + 1], fx)
    bottom = mix(image[y0 + 1, x0].astype(np.float64), image[y0 + 1, x0 + 1], fx)
    return mix(top, bottom, fy)


def surface_albedo(surface: Surface, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear albedo (N, 3) at surface coordinates (s, t) in metres."""
    if surface.photo < 0:  # plain: smooth, faint variation only
        wobble = 1 + PLAIN_NOISE * np.sin(s / (40 * surface.texel_m) + 3 * np.cos(t))
        return surface.color * wobble[:, None]
    photo = _photo(surface.photo)
    height, width = photo.shape[:2]
    cos, sin = np.cos(surface.angle), np.sin(surface.angle)
    x = (cos * s - sin * t) / surface.texel_m + surface.offset[0]
    y = (sin * s + cos * t) / surface.texel_m + surface.offset[1]
    texels = _bilinear(photo, _mirror(x, width), _mirror(y, height))
    grey = texels.mean(axis=1, keepdims=True)
    jittered = mix(grey, texels, surface.saturation) * surface.gain
    return np.clip(jittered, *ALBEDO_RANGE)


# --- scene layout -------------------------------------------------------------------------------
def _background(rng, camera: Camera, width: int, height: int, d_center: float, plain_p: float):
    """A slanted far plane whose disparity at the image centre is ``d_center`` px."""
    # The disparity of a plane is affine in (u, v): d = a + b (u - u0) + c (v - v0); its plane
    # is n . X = 1 with n = (b, c, a / fx) / B (left camera at the origin, fx = fy).
    slant = rng.uniform(0, BACKGROUND_SLANT)
    share = rng.uniform(0, 1)
    b = rng.choice([-1, 1]) * slant * share * d_center / (width / 2)
    c = rng.choice([-1, 1]) * slant * (1 - share) * d_center / (height / 2)
    normal = np.array([b, c, d_center / camera.fx]) / camera.baseline
    if rng.random() < SKY_PROBABILITY:
        sky_row = (height * rng.uniform(*SKY_HEIGHT_FRACTION), rng.uniform(-SKY_TILT, SKY_TILT))
    else:
        sky_row = (-np.inf, 0.0)
    depth = camera.baseline * camera.fx / d_center
    span = width * depth / camera.fx  # visible width of the plane, metres
    side = span * rng.uniform(*PLAIN_PATCH_FRACTION)
    s0, t0 = rng.uniform(-span / 2, span / 2 - side, 2)
    patch = (s0, s0 + side, t0, t0 + side)
    if rng.random() >= BACKGROUND_PLAIN_PATCH_PROBABILITY:
        patch = (0.0, 0.0, 0.0, 0.0)
    return Background(
        normal=normal,
        sky_row=sky_row,
        plain_patch=patch,
        surface=_surface(rng, depth / camera.fx, plain_p / 2),
        plain_color=rng.uniform(*ALBEDO_RANGE) * rng.uniform(0.6, 1.0, 3),
    )


def _primitive(rng, camera: Camera, width: int, height: int, disparity: float, plain_p, central):
    """A random object whose nearest point has at most ``disparity`` px.

    Its centre projects anywhere in the image, the nearest object's (``disparity`` the frame's
    largest) into the central part, so the frame's disparity range is seen.
    """
    kind = rng.choice(list(SHAPE_PROBABILITY), p=[p for _, p in SHAPE_PROBABILITY.values()])
    shape = SHAPE_PROBABILITY[kind][0]
    size_px = width * rng.uniform(*OBJECT_SIZE_FRACTION)
    span = CENTRAL_FRACTION if central else (0.0, 1.0)
    u, v = width * rng.uniform(*span), height * rng.uniform(*span)
    # half sizes in pixels at the object's depth, converted to metres below
    if kind == "plate":
        side = rng.uniform(0.6, 1.0, 2) * size_px / 2
        half_px = np.array([side[0], side[1], PLATE_THICKNESS_FRACTION * side.min()])
    elif kind == "box":
        half_px = rng.uniform(0.4, 1.0, 3) * size_px / 2
    elif kind == "sphere":
        half_px = np.full(3, size_px / 2)
    elif kind == "cylinder":
        radius = rng.uniform(0.25, 0.5) * size_px / 2
        half_px = np.array([radius, radius, rng.uniform(0.6, 1.0) * size_px / 2])
    else:  # bar or pole: long and thin
        thickness = rng.uniform(*THIN_WIDTH_PX) / 2
        half_px = np.array([thickness, thickness, width * rng.uniform(*THIN_LENGTH_FRACTION) / 2])
    # nearest point (bounding sphere) at the drawn disparity: Z_center = B fx / d + radius
    z_near = camera.baseline * camera.fx / disparity
    metres_per_px = z_near / camera.fx
    half = half_px * metres_per_px
    z_center = z_near + np.linalg.norm(half)
    center = np.array(
        [(u - camera.u0) * z_center / camera.fx, (v - camera.v0) * z_center / camera.fy, z_center]
    )
    surface = _surface(rng, metres_per_px, plain_p)
    return Primitive(shape, center, _rotation(rng), half, surface)


def random_scene(rng: np.random.Generator, camera: Camera, width: int, height: int, ranges):
    """Background and objects of one frame, nearest object first."""
    d_near = rng.uniform(*ranges.nearest_disparity_px)
    d_background = rng.uniform(*ranges.background_disparity_px)
    d_background = min(d_background, d_near / (2 * OBJECT_DISPARITY_FLOOR))
    background = _background(rng, camera, width, height, d_background, ranges.plain_probability)
    count = int(rng.integers(ranges.objects[0], ranges.objects[1] + 1))
    floor = OBJECT_DISPARITY_FLOOR * d_background * (1 + BACKGROUND_SLANT)
    # the nearest object reaches d_near; the others spread between the background and it
    disparities = [d_near] + list(rng.uniform(floor, d_near, count - 1))
    objects = [
        _primitive(rng, camera, width, height, d, ranges.plain_probability, central=k == 0)
        for k, d in enumerate(disparities)
    ]
    return background, objects


def search_range(disparity_gt: np.ndarray, margin_px: float) -> int:
    """SGBM's search range for a frame: the smallest multiple of 16 above its max disparity."""
    largest = float(disparity_gt.max(initial=0.0)) + margin_px
    return int(SGBM_RANGE_STEP * max(1, np.ceil(largest / SGBM_RANGE_STEP)))


# --- ray casting --------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Hits:
    """Per-ray intersections with one surface: depth (inf: miss), normal, surface coordinates."""

    depth: np.ndarray  # (P,) metres along Z (rays have unit Z)
    normal: np.ndarray  # (P, 3) unit, world frame, facing the ray
    s: np.ndarray  # (P,) metres
    t: np.ndarray  # (P,) metres


def _miss_where(hit: np.ndarray, depth: np.ndarray) -> np.ndarray:
    return np.where(hit, depth, np.inf)


def _hit_box(origin, rays, prim: Primitive) -> _Hits:
    """Slab test in the box's own frame; the entry face gives normal and texture axes."""
    o = (origin - prim.center) @ prim.rotation  # local origin (3,)
    d = rays @ prim.rotation  # local directions (P, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-prim.half - o) / d, (prim.half - o) / d
    near, far = np.minimum(t1, t2), np.maximum(t1, t2)
    enter, leave = near.max(axis=1), far.min(axis=1)
    hit = (enter <= leave) & (enter > 0)  # NaN (ray on a face plane) compares False: a miss
    face = np.argmax(np.nan_to_num(near, nan=-np.inf), axis=1)
    depth = np.where(hit, enter, 0.0)
    point = o + depth[:, None] * d
    rows = np.arange(len(face))
    local_normal = np.zeros_like(point)
    local_normal[rows, face] = np.sign(point[rows, face])  # outward: faces the camera on entry
    s = point[rows, (face + 1) % 3] + FACE_OFFSET_M * face  # each face shows another crop
    t = point[rows, (face + 2) % 3]
    return _Hits(_miss_where(hit, depth), local_normal @ prim.rotation.T, s, t)


def _hit_sphere(origin, rays, prim: Primitive) -> _Hits:
    """Nearer root of ``|o + t d - c|^2 = r^2``; texture in longitude / latitude (metres)."""
    radius = prim.half[0]
    oc = origin - prim.center
    a = np.einsum("pk,pk->p", rays, rays)
    b = rays @ oc
    disc = b**2 - a * (oc @ oc - radius**2)
    with np.errstate(invalid="ignore"):
        depth = (-b - np.sqrt(disc)) / a
    hit = (disc >= 0) & (depth > 0)
    depth = np.where(hit, depth, 0.0)
    normal = (oc + depth[:, None] * rays) / radius
    local = normal @ prim.rotation
    s = radius * np.arctan2(local[:, 0], local[:, 2])
    t = radius * np.arcsin(np.clip(local[:, 1], -1, 1))
    return _Hits(_miss_where(hit, depth), normal, s, t)


def _hit_cylinder(origin, rays, prim: Primitive) -> _Hits:
    """Finite capped cylinder along its local Z: the nearer of the side and the two caps."""
    radius, half_length = prim.half[0], prim.half[2]
    o = (origin - prim.center) @ prim.rotation
    d = rays @ prim.rotation
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = o[0] * d[:, 0] + o[1] * d[:, 1]
    disc = b**2 - a * (o[0] ** 2 + o[1] ** 2 - radius**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        side = (-b - np.sqrt(disc)) / a
        side_hit = (disc >= 0) & (side > 0) & (np.abs(o[2] + side * d[:, 2]) <= half_length)
        best = np.where(side_hit, side, np.inf)
        cap_sign = np.zeros(len(d))
        for sign in (-1.0, 1.0):
            cap = (sign * half_length - o[2]) / d[:, 2]
            x, y = o[0] + cap * d[:, 0], o[1] + cap * d[:, 1]
            cap_hit = (cap > 0) & (x**2 + y**2 <= radius**2) & (cap < best)
            best = np.where(cap_hit, cap, best)
            cap_sign = np.where(cap_hit, sign, cap_sign)
    hit = np.isfinite(best)
    depth = np.where(hit, best, 0.0)
    point = o + depth[:, None] * d
    on_cap = cap_sign != 0
    local_normal = np.where(
        on_cap[:, None],
        np.stack([np.zeros_like(cap_sign), np.zeros_like(cap_sign), cap_sign], axis=1),
        np.stack([point[:, 0], point[:, 1], np.zeros_like(cap_sign)], axis=1) / radius,
    )
    angle = np.arctan2(point[:, 1], point[:, 0])
    s = np.where(on_cap, point[:, 0] + FACE_OFFSET_M * cap_sign, radius * angle)
    t = np.where(on_cap, point[:, 1], point[:, 2])
    return _Hits(_miss_where(hit, depth), local_normal @ prim.rotation.T, s, t)


HIT = {BOX: _hit_box, SPHERE: _hit_sphere, CYLINDER: _hit_cylinder}


def _hit_background(origin, rays, background: Background, camera: Camera):
    """The far plane ``n . X = 1`` minus its sky; (hits, bool plain-patch mask)."""
    n = background.normal
    with np.errstate(divide="ignore"):
        depth = (1 - n @ origin) / (rays @ n)
    point = origin + np.where(np.isfinite(depth), depth, 0.0)[:, None] * rays
    # The sky cut is a plane through the left camera: the row a + b (u - u0) in the left view.
    row, tilt = background.sky_row
    sky = point[:, 1] < point[:, 2] * (row - camera.v0) / camera.fy + tilt * point[:, 0]
    hit = (depth > 0) & np.isfinite(depth) & ~sky
    unit = n / np.linalg.norm(n)
    across = np.cross([0.0, 1.0, 0.0], unit)
    across /= np.linalg.norm(across)
    up = np.cross(unit, across)
    centre = unit / np.linalg.norm(n)  # the plane's point nearest the left camera
    s, t = (point - centre) @ across, (point - centre) @ up
    s0, s1, t0, t1 = background.plain_patch
    plain = (s >= s0) & (s <= s1) & (t >= t0) & (t <= t1)
    normal = np.broadcast_to(-unit, rays.shape)  # n points away from the cameras
    return _Hits(_miss_where(hit, depth), normal, s, t), plain


def _render_view(background, objects, camera, width, height, origin_x, light: Lighting):
    """Depth (H, W; inf on sky) and linear radiance (H, W, 3) of one view."""
    dx, dy = ray_directions(camera, width, height)
    rays = np.stack(
        [
            np.broadcast_to(dx[None, :], (height, width)).ravel(),
            np.broadcast_to(dy[:, None], (height, width)).ravel(),
            np.ones(height * width),
        ],
        axis=1,
    )
    origin = np.array([origin_x, 0.0, 0.0])
    back, plain = _hit_background(origin, rays, background, camera)
    hits = [back] + [HIT[prim.shape](origin, rays, prim) for prim in objects]
    depths = np.stack([h.depth for h in hits])
    nearest = np.argmin(depths, axis=0)  # ties: the background (index 0) first
    depth = depths[nearest, np.arange(len(nearest))]
    # sky: a vertical gradient by ray elevation, textureless, as in the street scenes
    elevation = np.clip(-rays[:, 1] / np.hypot(rays[:, 1], 1.0) * 2.5, 0, 1)
    radiance = mix(light.sky_horizon, light.sky_zenith, elevation[:, None])
    surfaces = [background.surface] + [prim.surface for prim in objects]
    for k, (h, surface) in enumerate(zip(hits, surfaces, strict=True)):
        pick = np.flatnonzero((nearest == k) & np.isfinite(depth))
        if not len(pick):
            continue
        albedo = surface_albedo(surface, h.s[pick], h.t[pick])
        if k == 0:
            albedo = np.where(plain[pick, None], background.plain_color, albedo)
        lambert = np.clip(h.normal[pick] @ light.sun, 0, None)
        radiance[pick] = albedo * (light.ambient + lambert[:, None] * light.sun_color)
    return depth.reshape(height, width), radiance.reshape(height, width, 3)


def render_randomised_frame(
    seed: int, width: int, height: int, ranges: RandomisedRanges
) -> RandomisedFrame:
    """Render one random scene with its own rig: both views and exact left-view disparity."""
    rng = np.random.default_rng(seed)
    fx = rng.uniform(*ranges.fx_px)
    camera = Camera(rng.uniform(*ranges.baseline_m), fx, fx, width / 2, height / 2)
    background, objects = random_scene(rng, camera, width, height, ranges)
    light = random_lighting(rng)
    noise_sigma = rng.uniform(*SENSOR_NOISE_SIGMA)
    images, disparities = [], []
    for origin_x in (0.0, camera.baseline):
        depth, radiance = _render_view(background, objects, camera, width, height, origin_x, light)
        images.append(to_image(radiance, light, noise_sigma, rng))
        with np.errstate(divide="ignore"):
            disparities.append(np.where(np.isfinite(depth), camera.baseline * camera.fx / depth, 0))
    gt_valid = disparities[0] > 0
    disparity_gt = np.where(gt_valid, disparities[0], 0).astype(np.float32)
    occluded = occlusion(disparity_gt, disparities[1], gt_valid)
    return RandomisedFrame(
        StereoFrame(images[0], images[1], disparity_gt, gt_valid, occluded), camera
    )
