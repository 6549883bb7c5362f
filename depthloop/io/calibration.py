"""A rectified stereo rig's calibration, and metric depth from disparity.

Every layout's calibration comes down to three numbers: the focal length ``f`` (px), the
baseline ``B`` (m) and ``doffs`` (px), the x-difference of the two cameras' principal points
(zero where both views share one, as in Cityscapes and KITTI; Middlebury's ``calib.txt``
states it). Depth in metres is ``Z = B * f / (d + doffs)``.

Depth is written as float32 ``.npy`` in metres (0 where there is none), or as a uint16 PNG in
millimetres (0 where there is none, or where the depth lies beyond the 65535 mm the encoding
holds: write ``.npy`` for far range).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthloop.errors import file_error
from depthloop.io.cityscapes import Camera, encode_png

DEPTH_SUFFIXES = (".npy", ".png")  # float32 metres; uint16 millimetres
MILLIMETRES_PER_METRE = 1000.0
MAX_DEPTH_CODE = np.iinfo(np.uint16).max


@dataclass(frozen=True)
class StereoCalibration:
    """A rectified rig: ``focal_px`` (px), ``baseline_m`` (m), ``doffs_px`` (px), and the file
    it was read from (named in errors)."""

    focal_px: float
    baseline_m: float
    doffs_px: float
    source: Path

    @classmethod
    def from_camera(cls, camera: Camera, source: Path) -> StereoCalibration:
        """A Cityscapes camera JSON's rig: ``B = extrinsic.baseline``, ``f = intrinsic.fx``."""
        return cls(camera.fx, camera.baseline, 0.0, source)

    def depth(self, disparity: np.ndarray, has_value: np.ndarray) -> np.ndarray:
        """Metric depth of a disparity map.

        Args:
            disparity: float (H, W), px.
            has_value: bool (H, W): where ``disparity`` holds a value.

        Returns:
            float32 (H, W) depth in metres, ``B * f / (d + doffs)``; 0 where there is no value
            where ``d`` is 0 and there is no ``doffs`` (infinitely far).

        Raises:
            DepthloopError: ``d + doffs <= 0`` at a pixel with a value where the rig has a
                ``doffs`` (a doffs that is not this rig's, or a map that is not of this scene),
                or ``d < 0``; naming the calibration file.
        """
        shifted = np.asarray(disparity, np.float64) + self.doffs_px
        # with a doffs, d + doffs <= 0 is no depth at all; without, d = 0 is infinitely far
        negative = has_value & ((shifted <= 0) if self.doffs_px != 0 else (shifted < 0))
        if negative.any():
            raise file_error(
                self.source,
                f"d + doffs <= 0 at {int(negative.sum())} pixel(s) (doffs {self.doffs_px:g} px, "
                f"smallest d {float(np.min(disparity[negative])):g} px): no depth; check that "
                "this calibration belongs to the map's scene and that doffs is its own",
            )
        with np.errstate(divide="ignore"):
            depth = self.baseline_m * self.focal_px / shifted
        return np.where(has_value & (shifted > 0), depth, 0.0).astype(np.float32)


def check_positive(path: Path, values: dict[str, float]) -> None:
    """Refuse a calibration whose named values are not finite and > 0."""
    for key, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise file_error(path, f"{key} must be a finite number > 0, found {value!r}; fix it")


def encode_depth(depth: np.ndarray, suffix: str) -> bytes:
    """The bytes of a depth file.

    Args:
        depth: float32 (H, W), metres, 0 where there is none.
        suffix: ``.npy`` (float32 metres) or ``.png`` (uint16 millimetres, 0 none; a depth
            beyond 65535 mm is written as 0 too).

    Returns:
        The file's bytes.
    """
    if suffix == ".npy":
        return npy_bytes(depth.astype(np.float32))
    if suffix != ".png":
        raise ValueError(f"depth is written as .npy or .png, not {suffix!r}")
    millimetres = np.rint(np.asarray(depth, np.float64) * MILLIMETRES_PER_METRE)
    codes = np.where((millimetres > 0) & (millimetres <= MAX_DEPTH_CODE), millimetres, 0)
    return encode_png(codes.astype(np.uint16))


def npy_bytes(array: np.ndarray) -> bytes:
    """The bytes ``np.save`` writes for ``array`` (no pickles)."""
    import io

    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()
