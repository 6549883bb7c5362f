"""Camera rays and the Z-buffer: every pixel ray against every rectangle at once (NumPy).

Each rectangle is intersected only inside its screen bounding box.
"""

from __future__ import annotations

import numpy as np

from depthloop.data.synthetic.scene import IN_PLANE, Quad
from depthloop.io.cityscapes import Camera


def _screen_box(quad: Quad, camera: Camera, width: int, height: int, origin_x: float):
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


def ray_directions(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-column X/Z and per-row Y/Z slopes of the pixel rays (pixel centres at integers)."""
    dx = (np.arange(width, dtype=np.float64) - camera.u0) / camera.fx
    dy = (np.arange(height, dtype=np.float64) - camera.v0) / camera.fy
    return dx, dy


def cast(quads: list[Quad], camera: Camera, width: int, height: int, origin_x: float):
    """Z-buffer one view: (depth Z in metres, inf for no hit; index of the rectangle hit, -1)."""
    dx, dy = ray_directions(camera, width, height)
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
