"""Stage ``real_frames``: the real stereo pairs of ``depthloop.data.real_frames`` as a measured
Cityscapes test tree, written as the embedded data's frames are."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.data.real_frames import REAL_FRAMES, search_range
from depthloop.data.synthetic.render import StereoFrame
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import Frame, write_frame_index
from depthloop.io.outputs import atomic_dir
from depthloop.params import PARAMS_FILE
from depthloop.pipeline.synthesize import CITYSCAPES_FRAME_NUMBER, write_stereo_frame
from depthloop.stereo.matcher import measure_disparity

REAL_SPLIT = "test"  # a test set: no other split exists in the tree
REAL_CITY = "middlebury"


def write_real_tree(out_root: Path, names: list[str], block_size: int) -> dict:
    """Write the real frames ``names`` as a Cityscapes test tree (atomically); return a summary
    per frame: size, SGBM search range, hole share, SGBM error on its measured pixels."""
    unknown = [name for name in names if name not in REAL_FRAMES]
    if unknown or len(set(names)) != len(names):
        raise DepthloopError(
            f"{PARAMS_FILE}: real.frames {names} must name each of {list(REAL_FRAMES)} at most "
            f"once; found {unknown or 'a repeated name'}"
        )
    summary = {}
    with atomic_dir(out_root) as tmp:
        frames = []
        for index, name in enumerate(names):
            pair = REAL_FRAMES[name]()
            frame = Frame(REAL_SPLIT, REAL_CITY, index, CITYSCAPES_FRAME_NUMBER)
            max_disparity = search_range(pair.disparity_gt)
            disparity, valid = measure_disparity(pair.left, pair.right, max_disparity, block_size)
            # the writer reads the views and the exact disparity; occlusion is not written
            stereo = StereoFrame(
                pair.left, pair.right, pair.disparity_gt, pair.gt_valid, np.zeros_like(valid)
            )
            counts = write_stereo_frame(tmp, frame, stereo, disparity, valid, pair.camera)
            frames.append(frame)
            summary[name] = {
                "frame": frame.stem,
                "width": int(pair.left.shape[1]),
                "height": int(pair.left.shape[0]),
                "max_disparity": max_disparity,
                "hole_pct": 100.0 * counts["invalid"] / counts["pixels"],
                "sgbm_mae_px": counts["abs_error"] / counts["scored"],
            }
        write_frame_index(tmp / "frames.csv", frames)
    return summary
