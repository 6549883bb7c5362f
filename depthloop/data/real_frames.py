"""Real stereo frames with ground truth that ship inside installed packages: a test set only.

No model trains or early-stops on these frames; ``evaluate_real`` scores every fill on them.
``depthloop.pipeline.real_frames`` writes each pair as a Cityscapes ``test`` tree (left/right
RGB, camera JSON, the exact disparity as ``disparity_gt/``), measured by the project's own SGBM
code (``depthloop.stereo.matcher.measure_disparity``), so its holes are real matcher
failures: the left-border band, occlusions, textureless and uniqueness failures.

Frames:

- ``motorcycle``: Middlebury 2014 *Motorcycle*, the 741x500 version scikit-image ships
  (``skimage.data.stereo_motorcycle``, downsampled 4x by scikit-image, with its calibration),
  written as a Middlebury scene folder (``im0.png``, ``im1.png``, ``disp0.pfm``, ``calib.txt``)
  and read back through the Middlebury reader (``depthloop.io.middlebury``), as a user's scene
  is read.
- ``motorcycle_mirrored``: the same rig seen from the other camera: the right view mirrored
  left-right becomes a left view (and the mirrored left view its right view), so the occlusions
  and the left-border band fall on other surfaces. Its ground truth is the left ground truth
  forward-warped into the right view (the nearest surface wins); pixels only the right camera
  sees have none and are not scored.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthloop.io.cityscapes import Camera
from depthloop.io.middlebury import calibration_text, read_scene, write_scene

SGBM_STEP_PX = 16  # StereoSGBM's search range is a multiple of 16
# scikit-image's calibration of its 4x-downsampled Motorcycle pair (stereo_motorcycle docstring)
MOTORCYCLE_FX_PX = 994.978
MOTORCYCLE_U0_PX, MOTORCYCLE_V0_PX = 311.193, 254.877
MOTORCYCLE_BASELINE_M = 0.193001
MOTORCYCLE_DOFFS_PX = 31.086  # "principal point dx"


@dataclass(frozen=True)
class RealPair:
    """A rectified stereo pair with exact left-view disparity (float32 px, 0 where unknown)."""

    left: np.ndarray  # uint8 (H, W, 3)
    right: np.ndarray
    disparity_gt: np.ndarray
    camera: Camera

    @property
    def gt_valid(self) -> np.ndarray:
        return self.disparity_gt > 0


def motorcycle() -> RealPair:
    """Middlebury 2014 Motorcycle from scikit-image's wheel (NaN / inf: no ground truth)."""
    from skimage.data import stereo_motorcycle  # imported here: only this stage needs it

    left, right, disparity = stereo_motorcycle()
    known = np.isfinite(disparity) & (disparity > 0)
    camera = Camera(
        MOTORCYCLE_BASELINE_M, MOTORCYCLE_FX_PX, MOTORCYCLE_FX_PX, MOTORCYCLE_U0_PX,
        MOTORCYCLE_V0_PX,
    )  # fmt: skip
    exact = np.where(known, disparity, 0).astype(np.float32)
    return through_scene_folder(RealPair(left, right, exact, camera), MOTORCYCLE_DOFFS_PX)


def through_scene_folder(pair: RealPair, doffs_px: float) -> RealPair:
    """``pair`` written as a Middlebury scene folder and read back by the Middlebury reader
    (the same arrays and camera: PNG, PFM and the calib.txt numbers round-trip exactly)."""
    height, width = pair.disparity_gt.shape
    calibration = calibration_text(
        pair.camera, doffs_px, width, height, search_range(pair.disparity_gt)
    )
    with tempfile.TemporaryDirectory(prefix="middlebury-") as folder:
        scene = Path(folder) / "scene"
        write_scene(scene, pair.left, pair.right, pair.disparity_gt, pair.gt_valid, calibration)
        read = read_scene(scene)
    return RealPair(read.left, read.right, read.disparity, read.camera)


def right_view_disparity(disparity: np.ndarray) -> np.ndarray:
    """Forward-warp left-view disparity into the right view: left x lands at round(x - d).

    Where several left pixels land on one right pixel the nearest (largest d) wins; right
    pixels nothing lands on are 0 (unknown).
    """
    height, width = disparity.shape
    rows, cols = np.nonzero(disparity > 0)
    values = disparity[rows, cols]
    target = np.rint(cols - values).astype(np.int64)
    inside = target >= 0
    rows, target, values = rows[inside], target[inside], values[inside]
    warped = np.zeros(height * width, np.float32)
    # ascending order, so the largest disparity of each target pixel is written last and kept
    order = np.argsort(values, kind="stable")
    warped[(rows * width + target)[order]] = values[order]
    return warped.reshape(height, width)


def mirrored(pair: RealPair) -> RealPair:
    """The pair as the right camera sees it, mirrored into a left view (see the module doc)."""
    width = pair.left.shape[1]
    camera = pair.camera
    return RealPair(
        left=np.ascontiguousarray(pair.right[:, ::-1]),
        right=np.ascontiguousarray(pair.left[:, ::-1]),
        disparity_gt=np.ascontiguousarray(right_view_disparity(pair.disparity_gt)[:, ::-1]),
        camera=Camera(camera.baseline, camera.fx, camera.fy, width - 1 - camera.u0, camera.v0),
    )


REAL_FRAMES: dict[str, Callable[[], RealPair]] = {
    "motorcycle": motorcycle,
    "motorcycle_mirrored": lambda: mirrored(motorcycle()),
}


def search_range(disparity_gt: np.ndarray) -> int:
    """SGBM's search range for a pair: the smallest multiple of 16 above its largest disparity."""
    return int(np.floor(disparity_gt.max() / SGBM_STEP_PX) + 1) * SGBM_STEP_PX
