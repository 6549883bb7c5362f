"""Stage ``real_frames``: the real stereo pairs of ``depthloop.data.real_frames`` as a measured
Cityscapes test tree, written as the embedded data's frames are.

Every pair is written once per matcher of ``depthloop.stereo.matcher.MATCHERS`` asked for, as
a city of its own (``matcher_city``): ``middlebury`` for the project SGBM, ``middlebury_bm15``
and so on for the others, so that ``evaluate_real`` can score each matcher's holes as a group.
The frames are listed matcher by matcher: the hidden-mask protocol's next frame (donor offset
1) is then another pair, not the same pair's holes from another matcher.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from depthloop.data.real_frames import REAL_FRAMES, search_range
from depthloop.data.synthetic.render import StereoFrame
from depthloop.errors import DepthloopError
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import Frame, write_frame_index
from depthloop.params import PARAMS_FILE
from depthloop.pipeline.synthesize import CITYSCAPES_FRAME_NUMBER, write_stereo_frame
from depthloop.stereo.matcher import MATCHERS

REAL_SPLIT = "test"  # a test set: no other split exists in the tree
REAL_CITY = "middlebury"
PROJECT_MATCHER = "sgbm"  # its frames keep the plain city name


def matcher_city(matcher: str) -> str:
    """The city (folder and frame-name prefix) of the frames ``matcher`` measured."""
    return REAL_CITY if matcher == PROJECT_MATCHER else f"{REAL_CITY}_{matcher}"


def _check_names(key: str, names: Sequence[str], known: list[str]) -> None:
    """Raise DepthloopError unless ``names`` names each of ``known`` at most once."""
    unknown = [name for name in names if name not in known]
    if unknown or len(set(names)) != len(names) or not names:
        raise DepthloopError(
            f"{PARAMS_FILE}: {key} {names} must name each of {known} at most once, one at "
            f"least; found {unknown or 'a repeated name or none'}"
        )


def write_real_tree(
    out_root: Path,
    names: list[str],
    block_size: int,
    matchers: Sequence[str] = (PROJECT_MATCHER,),
) -> dict:
    """Write the real frames ``names``, each measured by every one of ``matchers`` (names of
    ``MATCHERS``; the project SGBM with window ``block_size``), as a Cityscapes test tree
    (atomically); return a summary per matcher and frame: size, search range, hole share, the
    matcher's error on its measured pixels."""
    _check_names("real.frames", names, list(REAL_FRAMES))
    _check_names("real.matchers", list(matchers), list(MATCHERS))
    pairs = {name: REAL_FRAMES[name]() for name in names}
    summary: dict[str, dict] = {}
    with atomic_dir(out_root) as tmp:
        frames = []
        for matcher in matchers:
            city = matcher_city(matcher)
            summary[city] = {}
            for index, (name, pair) in enumerate(pairs.items()):
                frame = Frame(REAL_SPLIT, city, index, CITYSCAPES_FRAME_NUMBER)
                max_disparity = search_range(pair.disparity_gt)
                disparity, valid = MATCHERS[matcher](
                    pair.left, pair.right, max_disparity, block_size
                )
                # the writer reads the views and the exact disparity; occlusion is not written
                stereo = StereoFrame(
                    pair.left, pair.right, pair.disparity_gt, pair.gt_valid, np.zeros_like(valid)
                )
                counts = write_stereo_frame(tmp, frame, stereo, disparity, valid, pair.camera)
                frames.append(frame)
                summary[city][name] = {
                    "frame": frame.stem,
                    "matcher": matcher,
                    "width": int(pair.left.shape[1]),
                    "height": int(pair.left.shape[0]),
                    "max_disparity": max_disparity,
                    "hole_pct": 100.0 * counts["invalid"] / counts["pixels"],
                    "matcher_mae_px": counts["abs_error"] / counts["scored"],
                }
        write_frame_index(tmp / "frames.csv", frames)
    return summary
