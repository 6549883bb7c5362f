"""Procedural materials: albedo of the 3D hit point, band-limited by the pixel footprint.

Both views see the same surface colours, so the right view is the left view warped by the exact
disparity.
"""

from __future__ import annotations

import numpy as np

TEXTURE_FADE_PX = (1.5, 3.0)  # detail finer than this many pixels fades to its mean (no aliasing)

# Materials (what a rectangle is made of); textures below, one function each.
SKY, ASPHALT, SIDEWALK, KERB, BRICK, PLASTER, PLAIN, CAR_BODY, CAR_GLASS, POLE, SIGN = range(11)
N_PARAMS = 6  # per-rectangle material parameters (meaning per material, see the textures)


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
    return mix(width / period, _band(distance, width, footprint), _fade(period, footprint))


def mix(a, b, weight):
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
    glass_cov = mix(mean_glass, glass_cov, resolved)
    frame_cov = mix(mean_frame, frame_cov, resolved) - glass_cov
    shade = 0.03 + 0.25 * _hash(col, row, seed) + 0.08 * np.clip(lt / win_h + 0.5, 0, 1)
    glass = shade[:, None] * np.array([0.8, 0.9, 1.0])
    frame_color = np.array([0.75, 0.74, 0.7])
    out = wall * (1 - glass_cov - frame_cov)[:, None]
    return out + glass * glass_cov[:, None] + frame_color * frame_cov[:, None]


def material_albedo(material: int, s, t, footprint, color, params, extent, seed: int) -> np.ndarray:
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
        marking = _band(s - centre, 0.15, footprint) * mix(
            dash / period, dashes, _fade(period, footprint)
        )
        stripes = _lines(s + 0.25, 1.0, 0.5, footprint)
        zebra = stripes * _band(t - zebra_z - zebra_len / 2, zebra_len, footprint) * (zebra_z > 0)
        paint = np.clip(marking + zebra, 0, 1)[:, None]
        return mix(color * grain[:, None], np.array([0.75, 0.75, 0.72]), paint)
    if material == SIDEWALK:  # paving slabs with dark joints and per-slab tone
        size = params[:, 0]
        joints = np.maximum(_lines(s, size, 0.02, footprint), _lines(t, size, 0.02, footprint))
        tone = mix(0.5, _hash(np.floor(s / size), np.floor(t / size), seed), _fade(size, footprint))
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
        tone = mix(0.5, _hash(np.floor(shifted / brick_w), row, seed), _fade(brick_h, footprint))
        joints = np.maximum(
            _lines(t, brick_h, mortar, footprint), _lines(shifted, brick_w, mortar, footprint)
        )
        brick = color * (0.8 + 0.4 * tone + 0.3 * _fbm(s, t, footprint, 0.5, 3, seed))[:, None]
        wall = mix(brick, np.array([0.55, 0.53, 0.5]), joints[:, None])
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
        paint = mix(paint, np.array([0.03, 0.03, 0.03]), tyre[:, None])
        paint = mix(paint, np.array([0.4, 0.4, 0.42]), rim[:, None])
        paint = mix(paint, np.array([0.7, 0.08, 0.05]), lamps[:, None])
        return mix(paint, np.array([0.8, 0.8, 0.78]), plate[:, None])
    if material == CAR_GLASS:  # dark windows with reflections, pillars at the ends
        pillars = np.maximum(_band(s, 0.15, footprint), _band(s - length, 0.15, footprint))
        reflection = 0.6 + 0.8 * t / height + 1.5 * _fbm(s, t, footprint, 0.8, 3, seed)
        return mix(color * reflection[:, None], np.array([0.05, 0.05, 0.05]), pillars[:, None])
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
        return mix(np.broadcast_to(color, (len(s), 3)), np.array([0.85, 0.85, 0.85]), white)
    raise ValueError(f"unknown material {material}")
