"""Procedural stereo street scenes: ray-cast left/right views, exact disparity, SGBM measurement.

World frame of the left camera: X right, Y down, Z forward (metres); the right camera sits at
``X = baseline``. The scene is a set of axis-aligned rectangles (road, sidewalks, kerbs, facades,
vehicle boxes, poles, signs); every pixel ray is intersected with all of them at once (NumPy,
per rectangle, restricted to its screen bounding box). Textures are functions of the 3D hit
point, band-limited by the pixel footprint, so both views see the same surface colours and the
right view is the left view warped by the exact disparity ``d = B * fx / Z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from depthloop.io.cityscapes import Camera

# --- rig and scene layout -------------------------------------------------------------------
CAMERA_HEIGHT_M = 1.22  # Cityscapes' camera sits behind the windscreen, ~1.2 m above the road
Z_NEAR_M = 0.5  # all geometry starts this far ahead, so every corner projects (Z > 0)
STREET_LENGTH_M = (60.0, 220.0)  # distance to the street's end (a far facade, or open road)
OPEN_ROAD_LENGTH_M = 400.0  # road length when the street has no far facade (d < 0.3 px there)
FAR_FACADE_PROBABILITY = 0.7
LANE_HALF_WIDTH_M = (3.0, 6.5)  # road edge on each side of the camera
SIDEWALK_WIDTH_M = (2.0, 5.0)
KERB_HEIGHT_M = (0.10, 0.16)
BUILDING_LENGTH_M = (7.0, 26.0)
BUILDING_HEIGHT_M = (7.0, 26.0)
BUILDING_SETBACK_M = 1.2  # facades step back from the sidewalk edge by up to this
BUILDING_DEPTH_M = 12.0  # side walls reach this far back from the facade
BUILDING_MATERIAL_PROBABILITY = (0.35, 0.45, 0.20)  # brick, plaster, plain (textureless)
PARKED_CAR_PROBABILITY = 0.65  # per parking slot along each kerb
PARKED_ZONE_M = (3.0, 70.0)  # parking slots start and end at these distances
VAN_PROBABILITY = 0.2
ONCOMING_CAR_PROBABILITY = 0.6  # a vehicle standing in the road ahead
POLE_SPACING_M = (12.0, 30.0)
SIGN_PROBABILITY = 0.6

# --- appearance -------------------------------------------------------------------------------
TEXTURE_FADE_PX = (1.5, 3.0)  # detail finer than this many pixels fades to its mean (no aliasing)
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

# --- SGBM measurement (OpenCV StereoSGBM, the full 5-path mode: deterministic, not threaded) ---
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
OCCLUSION_TOLERANCE_PX = 0.5  # left pixel hidden in the right view when disparities differ more

# Materials (what a rectangle is made of); textures below, one function each.
SKY, ASPHALT, SIDEWALK, KERB, BRICK, PLASTER, PLAIN, CAR_BODY, CAR_GLASS, POLE, SIGN = range(11)
N_PARAMS = 6  # per-rectangle material parameters (meaning per material, see the textures)


@dataclass(frozen=True)
class StereoFrame:
    """One rendered stereo pair with its exact disparity (left view)."""

    left: np.ndarray  # uint8 (H, W, 3) RGB
    right: np.ndarray  # uint8 (H, W, 3) RGB
    disparity_gt: np.ndarray  # float32 (H, W) px; 0 where gt_valid is False
    gt_valid: np.ndarray  # bool (H, W): geometry hit; False on sky and the ego hood
    occluded: np.ndarray  # bool (H, W): valid left pixels whose surface the right view cannot see


@dataclass(frozen=True)
class _Quad:
    """An axis-aligned rectangle: plane ``axis = coord``, bounds on the two other axes."""

    axis: int  # 0: X plane (facades, car sides), 1: Y plane (ground, tops), 2: Z plane (fronts)
    coord: float
    lo: tuple[float, float]  # lower bounds of the in-plane axes, in axis order (X, Y, Z)
    hi: tuple[float, float]
    material: int
    color: tuple[float, float, float]  # linear albedo
    params: tuple[float, ...] = ()
    seed: int = 0


IN_PLANE = {0: (1, 2), 1: (0, 2), 2: (0, 1)}  # the two axes spanning a rectangle of each axis


# --- scene generation -------------------------------------------------------------------------
def _box(lo: tuple, hi: tuple, material: int, color: tuple, params=(), seed=0) -> list[_Quad]:
    """Return the faces of an axis-aligned box that the rig can see (front, sides, top)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = [_Quad(2, z0, (x0, y0), (x1, y1), material, color, params, seed)]
    if x0 > 0:  # box right of both cameras: its left side faces them
        faces.append(_Quad(0, x0, (y0, z0), (y1, z1), material, color, params, seed))
    if x1 < 0:
        faces.append(_Quad(0, x1, (y0, z0), (y1, z1), material, color, params, seed))
    if y0 > 0:  # top below the cameras' height
        faces.append(_Quad(1, y0, (x0, z0), (x1, z1), material, color, params, seed))
    return faces


def _facade_params(rng: np.random.Generator) -> tuple[float, ...]:
    """Window grid: column spacing, floor height, window width, height, sill, grid offset."""
    spacing = rng.uniform(2.4, 4.0)
    floor = rng.uniform(2.9, 3.6)
    return (
        spacing,
        floor,
        rng.uniform(0.35, 0.55) * spacing,
        rng.uniform(0.4, 0.6) * floor,
        rng.uniform(-0.1, 0.2) * floor,
        rng.uniform(0.0, spacing),
    )


def _building_material(rng: np.random.Generator) -> tuple[int, tuple]:
    """Pick a facade material and albedo."""
    material = int(rng.choice([BRICK, PLASTER, PLAIN], p=BUILDING_MATERIAL_PROBABILITY))
    if material == BRICK:
        color = tuple(rng.uniform([0.35, 0.12, 0.07], [0.6, 0.3, 0.18]))
    else:
        tint = rng.uniform(0.35, 0.8)
        color = tuple(np.clip(tint * rng.uniform(0.85, 1.1, 3), 0.05, 0.95))
    return material, color


def _street_side(rng, side: int, facade_x: float, ground_y: float, z_end: float) -> list[_Quad]:
    """Facades (with their side walls) along one side of the street; ``side`` is -1 or +1."""
    quads = []
    z = Z_NEAR_M
    while z < z_end:
        length = rng.uniform(*BUILDING_LENGTH_M)
        z1 = min(z + length, z_end)
        height = rng.uniform(*BUILDING_HEIGHT_M)
        x = facade_x + side * rng.uniform(0.0, BUILDING_SETBACK_M) * (rng.random() < 0.5)
        material, color = _building_material(rng)
        params = _facade_params(rng)
        seed = int(rng.integers(2**31))
        top = ground_y - height
        quads.append(_Quad(0, x, (top, z), (ground_y, z1), material, color, params, seed))
        x_back = x + side * BUILDING_DEPTH_M
        quads.append(
            _Quad(
                2,
                z,
                (min(x, x_back), top),
                (max(x, x_back), ground_y),
                material,
                color,
                params,
                seed,
            )
        )
        z = z1
    return quads


def _vehicle(rng, x0: float, z0: float, ground_y: float, van: bool) -> list[_Quad]:
    """A car (body box + glass cabin) or a van (one tall box) with its rear/front at ``z0``."""
    paint = tuple(rng.uniform(0.03, 0.85) * rng.uniform(0.6, 1.0, 3))
    glass = (0.04, 0.05, 0.06)
    seed = int(rng.integers(2**31))
    width = rng.uniform(1.7, 2.0)
    if van:
        length, height = rng.uniform(4.8, 6.0), rng.uniform(2.0, 2.5)
        body = (x0, ground_y - height, z0), (x0 + width, ground_y - 0.02, z0 + length)
        return _box(*body, CAR_BODY, paint, (height,), seed)
    length, body_h, cabin_h = rng.uniform(3.8, 4.8), rng.uniform(0.75, 0.95), rng.uniform(0.45, 0.6)
    body = (x0, ground_y - body_h, z0), (x0 + width, ground_y - 0.02, z0 + length)
    cabin = (
        (x0 + 0.12, ground_y - body_h - cabin_h, z0 + 0.25 * length),
        (x0 + width - 0.12, ground_y - body_h, z0 + 0.8 * length),
    )
    return _box(*body, CAR_BODY, paint, (body_h,), seed) + _box(
        *cabin, CAR_GLASS, glass, (cabin_h,), seed
    )


def _parked_row(rng, x0: float, ground_y: float, z_end: float) -> list[_Quad]:
    """Vehicles parked bumper to bumper along a kerb, ``x0`` their left side."""
    quads = []
    z = rng.uniform(*PARKED_ZONE_M) * 0.1 + PARKED_ZONE_M[0]
    while z < min(PARKED_ZONE_M[1], z_end - 8.0):
        van = rng.random() < VAN_PROBABILITY
        if rng.random() < PARKED_CAR_PROBABILITY:
            quads += _vehicle(rng, x0, z, ground_y, van)
        z += (6.0 if van else 4.8) + rng.uniform(0.5, 2.5)
    return quads


def _poles(rng, x: float, ground_y: float, z_end: float) -> list[_Quad]:
    """Street-light and sign poles standing on the sidewalk at ``x``."""
    quads = []
    z = rng.uniform(4.0, 15.0)
    while z < min(z_end - 5.0, 90.0):
        height = rng.uniform(3.0, 5.5)
        top = ground_y - height
        gray = tuple(np.full(3, rng.uniform(0.15, 0.5)))
        seed = int(rng.integers(2**31))
        quads += _box((x - 0.06, top, z), (x + 0.06, ground_y, z + 0.12), POLE, gray, (), seed)
        if rng.random() < SIGN_PROBABILITY:
            color = [(0.05, 0.15, 0.6), (0.6, 0.05, 0.04), (0.75, 0.6, 0.05)][rng.integers(3)]
            size = rng.uniform(0.5, 0.75)
            quads.append(
                _Quad(
                    2,
                    z - 0.02,
                    (x - size / 2, top),
                    (x + size / 2, top + size),
                    SIGN,
                    color,
                    (size,),
                    seed,
                )
            )
        z += rng.uniform(*POLE_SPACING_M)
    return quads


def _street_scene(rng: np.random.Generator, baseline: float) -> list[_Quad]:
    """Lay out one street: road, kerbs, sidewalks, facades, vehicles, poles, far facade."""
    ground = CAMERA_HEIGHT_M
    left_edge = -rng.uniform(*LANE_HALF_WIDTH_M)
    right_edge = rng.uniform(*LANE_HALF_WIDTH_M)
    kerb = rng.uniform(*KERB_HEIGHT_M)
    walk = ground - kerb
    facade_left = left_edge - rng.uniform(*SIDEWALK_WIDTH_M)
    facade_right = right_edge + rng.uniform(*SIDEWALK_WIDTH_M)
    has_far_facade = rng.random() < FAR_FACADE_PROBABILITY
    z_end = rng.uniform(*STREET_LENGTH_M) if has_far_facade else OPEN_ROAD_LENGTH_M
    z_buildings = z_end if has_far_facade else rng.uniform(*STREET_LENGTH_M)
    asphalt = tuple(np.full(3, rng.uniform(0.12, 0.25)) * rng.uniform(0.95, 1.05, 3))
    center_line = (
        rng.uniform(left_edge + 2.5, right_edge - 2.5) if right_edge - left_edge > 7 else 0
    )
    zebra_z = rng.uniform(8.0, 40.0) if rng.random() < 0.4 else -1.0
    road_params = (
        center_line - left_edge,
        rng.uniform(6.0, 12.0),
        rng.uniform(2.0, 4.0),
        zebra_z,
        rng.uniform(3.0, 5.0),
    )
    stone = tuple(np.full(3, rng.uniform(0.3, 0.6)) * rng.uniform(0.9, 1.1, 3))
    paving = tuple(np.full(3, rng.uniform(0.3, 0.55)) * rng.uniform(0.9, 1.1, 3))
    tile = (rng.uniform(0.3, 0.6),)
    seed = int(rng.integers(2**31))
    back = BUILDING_SETBACK_M
    quads = [
        _Quad(
            1,
            ground,
            (left_edge, Z_NEAR_M),
            (right_edge, z_end),
            ASPHALT,
            asphalt,
            road_params,
            seed,
        ),
        _Quad(
            1,
            walk,
            (facade_left - back, Z_NEAR_M),
            (left_edge, z_buildings),
            SIDEWALK,
            paving,
            tile,
            seed + 1,
        ),
        _Quad(
            1,
            walk,
            (right_edge, Z_NEAR_M),
            (facade_right + back, z_buildings),
            SIDEWALK,
            paving,
            tile,
            seed + 2,
        ),
        _Quad(0, left_edge, (walk, Z_NEAR_M), (ground, z_buildings), KERB, stone, (), seed + 3),
        _Quad(0, right_edge, (walk, Z_NEAR_M), (ground, z_buildings), KERB, stone, (), seed + 4),
    ]
    quads += _street_side(rng, -1, facade_left, walk, z_buildings)
    quads += _street_side(rng, +1, facade_right, walk, z_buildings)
    if has_far_facade:
        material, color = _building_material(rng)
        height = rng.uniform(*BUILDING_HEIGHT_M)
        quads.append(
            _Quad(
                2,
                z_end,
                (facade_left - 40.0, ground - height),
                (facade_right + 40.0, ground),
                material,
                color,
                _facade_params(rng),
                int(rng.integers(2**31)),
            )
        )
    quads += _parked_row(rng, left_edge + 0.15, ground, z_end)
    quads += _parked_row(rng, right_edge - 2.15, ground, z_end)
    if rng.random() < ONCOMING_CAR_PROBABILITY:
        lane_x = rng.uniform(left_edge + 2.3, right_edge - 4.3) if right_edge - left_edge > 7 else 0
        quads += _vehicle(
            rng, lane_x, rng.uniform(9.0, 45.0), ground, rng.random() < VAN_PROBABILITY
        )
    quads += _poles(rng, left_edge - 0.5, walk, z_buildings)
    quads += _poles(rng, right_edge + 0.5, walk, z_buildings)
    return quads


# --- ray casting -----------------------------------------------------------------------------
def _screen_box(quad: _Quad, camera: Camera, width: int, height: int, origin_x: float):
    """Pixel bounding box (v0, v1, u0, u1) of a rectangle in one view, or None if off-screen."""
    a, b = IN_PLANE[quad.axis]
    corners = np.zeros((4, 3))
    corners[:, quad.axis] = quad.coord
    corners[:, a] = [quad.lo[0], quad.hi[0], quad.lo[0], quad.hi[0]]
    corners[:, b] = [quad.lo[1], quad.lo[1], quad.hi[1], quad.hi[1]]
    u = camera.u0 + camera.fx * (corners[:, 0] - origin_x) / corners[:, 2]
    v = camera.v0 + camera.fy * corners[:, 1] / corners[:, 2]
    u_lo, u_hi = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, width)
    v_lo, v_hi = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, height)
    if u_lo >= u_hi or v_lo >= v_hi:
        return None
    return v_lo, v_hi, u_lo, u_hi


def _ray_directions(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-column X/Z and per-row Y/Z slopes of the pixel rays (pixel centres at integers)."""
    dx = (np.arange(width, dtype=np.float64) - camera.u0) / camera.fx
    dy = (np.arange(height, dtype=np.float64) - camera.v0) / camera.fy
    return dx, dy


def _cast(quads: list[_Quad], camera: Camera, width: int, height: int, origin_x: float):
    """Z-buffer one view: (depth Z in metres, inf for no hit; index of the rectangle hit, -1)."""
    dx, dy = _ray_directions(camera, width, height)
    depth = np.full((height, width), np.inf)
    index = np.full((height, width), -1, dtype=np.int32)
    for i, quad in enumerate(quads):
        box = _screen_box(quad, camera, width, height, origin_x)
        if box is None:
            continue
        v_lo, v_hi, u_lo, u_hi = box
        du, dv = dx[u_lo:u_hi], dy[v_lo:v_hi]
        (lo_a, lo_b), (hi_a, hi_b) = quad.lo, quad.hi
        with np.errstate(divide="ignore", invalid="ignore"):
            if quad.axis == 0:  # X plane: depth depends on the column only
                z_col = (quad.coord - origin_x) / du
                y = z_col[None, :] * dv[:, None]
                hit = ((z_col >= lo_b) & (z_col <= hi_b))[None, :] & (y >= lo_a) & (y <= hi_a)
                z = np.broadcast_to(z_col[None, :], hit.shape)
            elif quad.axis == 1:  # Y plane: depth depends on the row only
                z_row = quad.coord / dv
                x = origin_x + z_row[:, None] * du[None, :]
                hit = ((z_row >= lo_b) & (z_row <= hi_b))[:, None] & (x >= lo_a) & (x <= hi_a)
                z = np.broadcast_to(z_row[:, None], hit.shape)
            else:  # Z plane: constant depth, separable bounds
                x, y = origin_x + quad.coord * du, quad.coord * dv
                hit = ((y >= lo_b) & (y <= hi_b))[:, None] & ((x >= lo_a) & (x <= hi_a))[None, :]
                z = np.full(hit.shape, quad.coord)
        depth_window = depth[v_lo:v_hi, u_lo:u_hi]
        closer = hit & (z < depth_window)
        depth_window[closer] = z[closer]
        index[v_lo:v_hi, u_lo:u_hi][closer] = i
    return depth, index


# --- textures ----------------------------------------------------------------------------------
def _hash(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Hash integer lattice points to uniform floats in [0, 1) (integer mixing, wraps mod 2^32)."""
    h = ix.astype(np.int64).astype(np.uint32) * np.uint32(374761393)
    h = h + iy.astype(np.int64).astype(np.uint32) * np.uint32(668265263)
    h = h + np.uint32((seed * 2246822519) % 2**32)
    h = (h ^ (h >> np.uint32(13))) * np.uint32(1274126177)
    h = h ^ (h >> np.uint32(16))
    return h.astype(np.float64) / 2**32


def _fade(period: np.ndarray | float, footprint: np.ndarray) -> np.ndarray:
    """Weight in [0, 1] of detail with this period: 0 once it is finer than ~1.5 pixels."""
    pixels = period / footprint
    return np.clip((pixels - TEXTURE_FADE_PX[0]) / (TEXTURE_FADE_PX[1] - TEXTURE_FADE_PX[0]), 0, 1)


def _value_noise(s: np.ndarray, t: np.ndarray, wavelength: float, seed: int) -> np.ndarray:
    """Smooth lattice noise in [-0.5, 0.5] (smoothstep-interpolated hashed corners)."""
    x, y = s / wavelength, t / wavelength
    ix, iy = np.floor(x), np.floor(y)
    fx, fy = x - ix, y - iy
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    top = _hash(ix, iy, seed) * (1 - fx) + _hash(ix + 1, iy, seed) * fx
    bottom = _hash(ix, iy + 1, seed) * (1 - fx) + _hash(ix + 1, iy + 1, seed) * fx
    return top * (1 - fy) + bottom * fy - 0.5


def _fbm(s, t, footprint, wavelength: float, octaves: int, seed: int, gain: float = 0.6):
    """Band-limited fractal noise: octaves finer than the pixel footprint fade out."""
    total = np.zeros_like(s)
    for k in range(octaves):
        w = wavelength / 2**k
        total += gain**k * _fade(w, footprint) * _value_noise(s, t, w, seed + k)
    return total


def _band(distance: np.ndarray, width, footprint: np.ndarray) -> np.ndarray:
    """Coverage of a band ``|distance| < width / 2`` by a pixel of this footprint (box filter)."""
    half = width / 2
    overlap = np.minimum(distance + footprint / 2, half) - np.maximum(
        distance - footprint / 2, -half
    )
    return np.clip(overlap, 0, None) / footprint


def _lines(coord, period, width, footprint) -> np.ndarray:
    """Coverage of periodic lines (joints, mortar) at multiples of ``period``."""
    distance = coord - period * np.round(coord / period)
    return _mix(width / period, _band(distance, width, footprint), _fade(period, footprint))


def _mix(a, b, weight):
    """Linear blend ``a + weight * (b - a)``, broadcasting colours over pixels."""
    return a + weight * (b - a)


def _windows(s, t, footprint, params, height, wall: np.ndarray, seed: int) -> np.ndarray:
    """Paint a grid of framed glass windows over a facade albedo (N, 3)."""
    spacing, floor, win_w, win_h, sill, offset = (params[:, k] for k in range(N_PARAMS))
    col = np.floor((s + offset) / spacing)
    row = np.floor(t / floor)
    ls = s + offset - (col + 0.5) * spacing
    lt = t - (row + 0.5) * floor - sill
    frame = 0.12
    glass_cov = _band(ls, win_w, footprint) * _band(lt, win_h, footprint)
    frame_cov = _band(ls, win_w + 2 * frame, footprint) * _band(lt, win_h + 2 * frame, footprint)
    below_roof = (row + 1) * floor < height - 0.3
    glass_cov, frame_cov = glass_cov * below_roof, frame_cov * below_roof
    resolved = _fade(spacing, footprint)
    mean_glass = win_w * win_h / (spacing * floor) * below_roof
    mean_frame = (win_w + 2 * frame) * (win_h + 2 * frame) / (spacing * floor) * below_roof
    glass_cov = _mix(mean_glass, glass_cov, resolved)
    frame_cov = _mix(mean_frame, frame_cov, resolved) - glass_cov
    shade = 0.03 + 0.25 * _hash(col, row, seed) + 0.08 * np.clip(lt / win_h + 0.5, 0, 1)
    glass = shade[:, None] * np.array([0.8, 0.9, 1.0])
    frame_color = np.array([0.75, 0.74, 0.7])
    out = wall * (1 - glass_cov - frame_cov)[:, None]
    return out + glass * glass_cov[:, None] + frame_color * frame_cov[:, None]


def _albedo(material: int, s, t, footprint, color, params, extent, seed: int) -> np.ndarray:
    """Linear albedo (N, 3) of one material at local surface coordinates (s, t) in metres.

    ``s`` runs along the surface (Z on X planes, else X), ``t`` is the height above the
    rectangle's bottom on vertical surfaces and Z on the ground. ``extent`` is (length, height).
    """
    length, height = extent[:, 0], extent[:, 1]
    if material == ASPHALT:  # grain + patches; centre-line dashes and an optional zebra crossing
        grain = (
            1
            + 0.6 * _fbm(s, t, footprint, 0.4, 6, seed, gain=0.85)
            + 0.3 * _value_noise(s, t, 7.0, seed)
        )
        centre, period, dash, zebra_z, zebra_len = (params[:, k] for k in range(5))
        dashes = _band(t - period * np.round(t / period), dash, footprint)
        marking = _band(s - centre, 0.15, footprint) * _mix(
            dash / period, dashes, _fade(period, footprint)
        )
        stripes = _lines(s + 0.25, 1.0, 0.5, footprint)
        zebra = stripes * _band(t - zebra_z - zebra_len / 2, zebra_len, footprint) * (zebra_z > 0)
        paint = np.clip(marking + zebra, 0, 1)[:, None]
        return _mix(color * grain[:, None], np.array([0.75, 0.75, 0.72]), paint)
    if material == SIDEWALK:  # paving slabs with dark joints and per-slab tone
        size = params[:, 0]
        joints = np.maximum(_lines(s, size, 0.02, footprint), _lines(t, size, 0.02, footprint))
        tone = _mix(
            0.5, _hash(np.floor(s / size), np.floor(t / size), seed), _fade(size, footprint)
        )
        grain = 1 + 0.35 * (tone - 0.5) + 0.4 * _fbm(s, t, footprint, 0.3, 5, seed)
        return color * (grain * (1 - 0.6 * joints))[:, None]
    if material == KERB:  # granite blocks
        joints = _lines(s, 1.0, 0.015, footprint)
        grain = 1 + 0.4 * _fbm(s, t, footprint, 0.2, 4, seed)
        return color * (grain * (1 - 0.5 * joints))[:, None]
    if material == BRICK:  # running bond, per-brick tone, mortar joints, windows
        brick_h, brick_w, mortar = 0.075, 0.24, 0.012
        row = np.floor(t / brick_h)
        shifted = s + 0.5 * brick_w * (row % 2)
        tone = _mix(0.5, _hash(np.floor(shifted / brick_w), row, seed), _fade(brick_h, footprint))
        joints = np.maximum(
            _lines(t, brick_h, mortar, footprint), _lines(shifted, brick_w, mortar, footprint)
        )
        brick = color * (0.8 + 0.4 * tone + 0.3 * _fbm(s, t, footprint, 0.5, 3, seed))[:, None]
        wall = _mix(brick, np.array([0.55, 0.53, 0.5]), joints[:, None])
        return _windows(s, t, footprint, params, height, wall, seed)
    if material == PLASTER:  # rough render with stains, windows
        grain = 1 + 0.35 * _fbm(s, t, footprint, 1.2, 7, seed) + 0.3 * _value_noise(s, t, 5.0, seed)
        return _windows(s, t, footprint, params, height, color * grain[:, None], seed)
    if material == PLAIN:  # smooth painted wall: almost no texture (stereo fails here)
        return color * (1 + 0.03 * _value_noise(s, t, 15.0, seed))[:, None]
    if material == CAR_BODY:  # glossy paint; wheels on the sides, lights and plate on the ends
        hub = np.minimum(np.abs(s - 0.85), np.abs(s - (length - 0.85)))
        radius = np.hypot(hub, t - 0.34)
        tyre = np.clip((0.33 - radius) / footprint + 0.5, 0, 1) * (length > 2.5)
        rim = np.clip((0.18 - radius) / footprint + 0.5, 0, 1) * (length > 2.5)
        lamps = (
            _band(np.minimum(s, length - s) - 0.25, 0.25, footprint)
            * _band(height - t - 0.25, 0.15, footprint)
            * (length < 2.5)
        )
        plate = (
            _band(s - length / 2, 0.5, footprint) * _band(t - 0.4, 0.12, footprint) * (length < 2.5)
        )
        paint = (
            color * (1 + 0.06 * _fbm(s, t, footprint, 0.6, 3, seed) + 0.15 * t / height)[:, None]
        )
        paint = _mix(paint, np.array([0.03, 0.03, 0.03]), tyre[:, None])
        paint = _mix(paint, np.array([0.4, 0.4, 0.42]), rim[:, None])
        paint = _mix(paint, np.array([0.7, 0.08, 0.05]), lamps[:, None])
        return _mix(paint, np.array([0.8, 0.8, 0.78]), plate[:, None])
    if material == CAR_GLASS:  # dark windows with reflections, pillars at the ends
        pillars = np.maximum(_band(s, 0.15, footprint), _band(s - length, 0.15, footprint))
        reflection = 0.6 + 0.8 * t / height + 1.5 * _fbm(s, t, footprint, 0.8, 3, seed)
        return _mix(color * reflection[:, None], np.array([0.05, 0.05, 0.05]), pillars[:, None])
    if material == POLE:  # painted metal
        return (
            color * (1 + 0.2 * _fbm(s, t, footprint, 0.5, 3, seed) + 0.1 * np.sin(t * 8))[:, None]
        )
    if material == SIGN:  # coloured plate, white border and a white bar
        size = params[:, 0]
        inner = _band(s - size / 2, size - 0.1, footprint) * _band(
            t - size / 2, size - 0.1, footprint
        )
        bar = _band(s - size / 2, 0.6 * size, footprint) * _band(
            t - size / 2, 0.15 * size, footprint
        )
        white = np.clip(1 - inner + bar, 0, 1)[:, None]
        return _mix(np.broadcast_to(color, (len(s), 3)), np.array([0.85, 0.85, 0.85]), white)
    raise ValueError(f"unknown material {material}")


# --- shading -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Lighting:
    sun: np.ndarray  # unit vector towards the sun (X, Y down, Z)
    sun_color: np.ndarray
    ambient: np.ndarray
    exposure: float
    sky_horizon: np.ndarray
    sky_zenith: np.ndarray
    hood_color: np.ndarray


def _random_lighting(rng: np.random.Generator) -> _Lighting:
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
    return _Lighting(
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


def _shade(quads, depth, index, camera: Camera, origin_x: float, light: _Lighting) -> np.ndarray:
    """Linear radiance (H, W, 3) of one view from its Z-buffer."""
    height, width = depth.shape
    dx, dy = _ray_directions(camera, width, height)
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
    sky = _mix(light.sky_horizon, light.sky_zenith, elevation[:, None])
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
            albedo[pick] = _albedo(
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


def _hood(width: int, height: int, light: _Lighting) -> np.ndarray:
    """Linear radiance (H, W, 3) of the hood: dark paint with a soft highlight band."""
    v = np.linspace(0, 1, height)[:, None]
    u = np.linspace(-1, 1, width)[None, :]
    highlight = 0.5 * np.exp(-(((v - 0.9) * 12) ** 2)) * (1 - 0.5 * u**2)
    return light.hood_color * (1 + highlight)[..., None] + 0.02


def _to_image(radiance: np.ndarray, light: _Lighting, noise_sigma: float, rng) -> np.ndarray:
    """Expose, gamma-encode, blur (optics) and add read noise: uint8 RGB."""
    encoded = 255 * np.clip(radiance * light.exposure, 0, 1) ** (1 / GAMMA)
    blurred = cv2.GaussianBlur(encoded.astype(np.float32), (0, 0), SENSOR_BLUR_SIGMA_PX)
    noisy = blurred + rng.normal(0, noise_sigma, blurred.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def _occlusion(disparity_left, disparity_right, valid_left) -> np.ndarray:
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
    quads = _street_scene(rng, camera.baseline)
    light = _random_lighting(rng)
    noise_sigma = rng.uniform(*SENSOR_NOISE_SIGMA)
    hood = ego_vehicle_mask(width, height)
    hood_radiance = _hood(width, height, light)
    images, disparities = [], []
    for origin_x in (0.0, camera.baseline):
        depth, index = _cast(quads, camera, width, height, origin_x)
        radiance = _shade(quads, depth, index, camera, origin_x, light)
        radiance[hood] = hood_radiance[hood]  # the hood is fixed to the rig: same in both views
        images.append(_to_image(radiance, light, noise_sigma, rng))
        with np.errstate(divide="ignore"):
            disparities.append(np.where(np.isfinite(depth), camera.baseline * camera.fx / depth, 0))
    gt_valid = (disparities[0] > 0) & ~hood
    disparity_gt = np.where(gt_valid, disparities[0], 0).astype(np.float32)
    occluded = _occlusion(disparity_gt, disparities[1], gt_valid)
    return StereoFrame(images[0], images[1], disparity_gt, gt_valid, occluded)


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
