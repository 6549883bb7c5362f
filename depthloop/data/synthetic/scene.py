"""Street layout: the axis-aligned rectangles (road, kerbs, sidewalks, facades, vehicles, poles).

World frame of the left camera: X right, Y down, Z forward (metres); the right camera sits at
``X = baseline``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depthloop.data.synthetic.textures import (
    ASPHALT,
    BRICK,
    CAR_BODY,
    CAR_GLASS,
    KERB,
    PLAIN,
    PLASTER,
    POLE,
    SIDEWALK,
    SIGN,
)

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


@dataclass(frozen=True)
class Quad:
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
def box(lo: tuple, hi: tuple, material: int, color: tuple, params=(), seed=0) -> list[Quad]:
    """Return the faces of an axis-aligned box that the rig can see (front, sides, top)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = [Quad(2, z0, (x0, y0), (x1, y1), material, color, params, seed)]
    if x0 > 0:  # box right of both cameras: its left side faces them
        faces.append(Quad(0, x0, (y0, z0), (y1, z1), material, color, params, seed))
    if x1 < 0:
        faces.append(Quad(0, x1, (y0, z0), (y1, z1), material, color, params, seed))
    if y0 > 0:  # top below the cameras' height
        faces.append(Quad(1, y0, (x0, z0), (x1, z1), material, color, params, seed))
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


def _street_side(rng, side: int, facade_x: float, ground_y: float, z_end: float) -> list[Quad]:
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
        quads.append(Quad(0, x, (top, z), (ground_y, z1), material, color, params, seed))
        x_back = x + side * BUILDING_DEPTH_M
        quads.append(
            Quad(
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


def _vehicle(rng, x0: float, z0: float, ground_y: float, van: bool) -> list[Quad]:
    """A car (body box + glass cabin) or a van (one tall box) with its rear/front at ``z0``."""
    paint = tuple(rng.uniform(0.03, 0.85) * rng.uniform(0.6, 1.0, 3))
    glass = (0.04, 0.05, 0.06)
    seed = int(rng.integers(2**31))
    width = rng.uniform(1.7, 2.0)
    if van:
        length, height = rng.uniform(4.8, 6.0), rng.uniform(2.0, 2.5)
        body = (x0, ground_y - height, z0), (x0 + width, ground_y - 0.02, z0 + length)
        return box(*body, CAR_BODY, paint, (height,), seed)
    length, body_h, cabin_h = rng.uniform(3.8, 4.8), rng.uniform(0.75, 0.95), rng.uniform(0.45, 0.6)
    body = (x0, ground_y - body_h, z0), (x0 + width, ground_y - 0.02, z0 + length)
    cabin = (
        (x0 + 0.12, ground_y - body_h - cabin_h, z0 + 0.25 * length),
        (x0 + width - 0.12, ground_y - body_h, z0 + 0.8 * length),
    )
    return box(*body, CAR_BODY, paint, (body_h,), seed) + box(
        *cabin, CAR_GLASS, glass, (cabin_h,), seed
    )


def _parked_row(rng, x0: float, ground_y: float, z_end: float) -> list[Quad]:
    """Vehicles parked bumper to bumper along a kerb, ``x0`` their left side."""
    quads = []
    z = rng.uniform(*PARKED_ZONE_M) * 0.1 + PARKED_ZONE_M[0]
    while z < min(PARKED_ZONE_M[1], z_end - 8.0):
        van = rng.random() < VAN_PROBABILITY
        if rng.random() < PARKED_CAR_PROBABILITY:
            quads += _vehicle(rng, x0, z, ground_y, van)
        z += (6.0 if van else 4.8) + rng.uniform(0.5, 2.5)
    return quads


def _poles(rng, x: float, ground_y: float, z_end: float) -> list[Quad]:
    """Street-light and sign poles standing on the sidewalk at ``x``."""
    quads = []
    z = rng.uniform(4.0, 15.0)
    while z < min(z_end - 5.0, 90.0):
        height = rng.uniform(3.0, 5.5)
        top = ground_y - height
        gray = tuple(np.full(3, rng.uniform(0.15, 0.5)))
        seed = int(rng.integers(2**31))
        quads += box((x - 0.06, top, z), (x + 0.06, ground_y, z + 0.12), POLE, gray, (), seed)
        if rng.random() < SIGN_PROBABILITY:
            color = [(0.05, 0.15, 0.6), (0.6, 0.05, 0.04), (0.75, 0.6, 0.05)][rng.integers(3)]
            size = rng.uniform(0.5, 0.75)
            quads.append(
                Quad(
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


def street_scene(rng: np.random.Generator, baseline: float) -> list[Quad]:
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
        Quad(
            1,
            ground,
            (left_edge, Z_NEAR_M),
            (right_edge, z_end),
            ASPHALT,
            asphalt,
            road_params,
            seed,
        ),
        Quad(
            1,
            walk,
            (facade_left - back, Z_NEAR_M),
            (left_edge, z_buildings),
            SIDEWALK,
            paving,
            tile,
            seed + 1,
        ),
        Quad(
            1,
            walk,
            (right_edge, Z_NEAR_M),
            (facade_right + back, z_buildings),
            SIDEWALK,
            paving,
            tile,
            seed + 2,
        ),
        Quad(0, left_edge, (walk, Z_NEAR_M), (ground, z_buildings), KERB, stone, (), seed + 3),
        Quad(0, right_edge, (walk, Z_NEAR_M), (ground, z_buildings), KERB, stone, (), seed + 4),
    ]
    quads += _street_side(rng, -1, facade_left, walk, z_buildings)
    quads += _street_side(rng, +1, facade_right, walk, z_buildings)
    if has_far_facade:
        material, color = _building_material(rng)
        height = rng.uniform(*BUILDING_HEIGHT_M)
        quads.append(
            Quad(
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
