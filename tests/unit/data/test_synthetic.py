"""Synthetic stereo scenes: geometry-consistent views, realistic SGBM holes, a readable tree."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from depthloop.data.synthetic.render import render_stereo_frame
from depthloop.data.synthetic.shading import ego_vehicle_mask
from depthloop.io.cityscapes import Camera, decode_disparity, read_disparity, read_rgb
from depthloop.pipeline.synthesize import synthesize
from depthloop.stereo.matcher import measure_disparity

TINY = (96, 48)
MODERATE = (320, 160)  # large enough for SGBM's windows to behave as at full size
BASELINE_M = 0.209


def camera_for(width: int, height: int) -> Camera:
    fx = 2262.0 * width / 2048
    return Camera(BASELINE_M, fx, fx, width / 2, height / 2)


@pytest.fixture(scope="module")
def moderate_frames():
    width, height = MODERATE
    camera = camera_for(width, height)
    frames = [render_stereo_frame(seed, width, height, camera) for seed in range(4)]
    measured = [measure_disparity(f.left, f.right, 48, 5) for f in frames]
    hood = ego_vehicle_mask(width, height)
    return frames, [(np.where(hood, 0, d), v & ~hood) for d, v in measured]


def warp_right_to_left(right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """Sample the right view at u - d (bilinear): the left view where d is right."""
    height, width = disparity.shape
    map_x = (np.arange(width)[None, :] - disparity).astype(np.float32)
    map_y = np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], map_x.shape).copy()
    return cv2.remap(right.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)


def test_right_view_is_left_warped_by_ground_truth():
    width, height = 192, 96
    frame = render_stereo_frame(3, width, height, camera_for(width, height))
    visible = frame.gt_valid & ~frame.occluded
    visible[:, :2] = visible[:, -2:] = False
    assert visible.mean() > 0.4
    left = frame.left.astype(np.float32)
    error = np.abs(warp_right_to_left(frame.right, frame.disparity_gt) - left).mean(axis=2)
    shifted = np.abs(warp_right_to_left(frame.right, frame.disparity_gt + 1.5) - left).mean(axis=2)
    # Residual: sensor noise of two views plus bilinear resampling, a few 8-bit levels.
    assert np.median(error[visible]) < 3.0
    assert error[visible].mean() < 2 * shifted[visible].mean() / 3


def test_ground_truth_is_disparity_of_the_geometry():
    width, height = TINY
    camera = camera_for(width, height)
    frame = render_stereo_frame(0, width, height, camera)
    assert frame.disparity_gt.dtype == np.float32
    hood = ego_vehicle_mask(width, height)
    assert not frame.gt_valid[hood].any()
    assert (frame.disparity_gt[~frame.gt_valid] == 0).all()
    # The road row just above the hood centre: d = B * fx / Z with Z = h * fy / (v - v0).
    v = int(np.flatnonzero(~hood[:, width // 2])[-1])
    depth = 1.22 * camera.fy / (v - camera.v0)
    assert frame.disparity_gt[v, width // 2] == pytest.approx(BASELINE_M * camera.fx / depth, 1e-3)


def test_invalid_fraction_is_cityscapes_like(moderate_frames):
    _, measured = moderate_frames
    invalid = [1 - valid.mean() for _, valid in measured]
    assert 0.35 <= np.mean(invalid) <= 0.65
    assert all(0.2 <= fraction <= 0.8 for fraction in invalid)


def test_sgbm_is_accurate_where_it_measures(moderate_frames):
    frames, measured = moderate_frames
    errors = np.concatenate(
        [
            np.abs(d - f.disparity_gt)[v & f.gt_valid]
            for f, (d, v) in zip(frames, measured, strict=True)
        ]
    )
    assert errors.size > 0.3 * sum(f.gt_valid.size for f in frames)
    assert errors.mean() < 0.6
    assert (errors > 1.0).mean() < 0.12


def test_sky_and_hood_hold_no_measurement(moderate_frames):
    frames, measured = moderate_frames
    hood = ego_vehicle_mask(*MODERATE)
    for frame, (disparity, valid) in zip(frames, measured, strict=True):
        assert not valid[hood].any()
        sky = ~frame.gt_valid & ~hood
        assert sky.sum() > 0
        # SGBM fattens object borders a few pixels into the sky; the open sky stays a hole.
        open_sky = cv2.distanceTransform(sky.astype(np.uint8), cv2.DIST_L2, 3) > 10
        assert open_sky.sum() > 100
        assert valid[open_sky].mean() < 0.005
        assert valid[sky].mean() < 0.3
        assert (disparity[~valid] == 0).all()


def test_same_seed_same_bytes_other_seed_other_scene():
    width, height = TINY
    camera = camera_for(width, height)
    first, again = (render_stereo_frame(7, width, height, camera) for _ in range(2))
    other = render_stereo_frame(8, width, height, camera)
    assert first.left.tobytes() == again.left.tobytes()
    assert first.right.tobytes() == again.right.tobytes()
    assert first.disparity_gt.tobytes() == again.disparity_gt.tobytes()
    assert np.abs(first.left.astype(int) - other.left).mean() > 5
    assert not np.array_equal(first.gt_valid, other.gt_valid)


def test_stage_writes_a_cityscapes_tree(tmp_path):
    width, height = TINY
    splits = {"train": 2, "test": 1}
    kwargs = dict(
        width=width,
        height=height,
        seed=1,
        baseline_m=BASELINE_M,
        fx_px=106.0,
        max_disparity=16,
        block_size=3,
    )
    summary = synthesize(tmp_path / "one", splits, workers=1, **kwargs)
    synthesize(tmp_path / "two", splits, workers=2, **kwargs)
    assert summary["frames"] == 3
    assert 0 < summary["invalid_fraction"] < 1
    lefts = sorted((tmp_path / "one" / "leftImg8bit").glob("*/*/*_leftImg8bit.png"))
    assert len(lefts) == 3
    cities = {split: {p.parent.name for p in lefts if p.parts[-3] == split} for split in splits}
    assert not cities["train"] & cities["test"]
    for left in lefts:
        split, city, stem = left.parts[-3], left.parent.name, left.name[: -len("_leftImg8bit.png")]
        base = tmp_path / "one"
        assert read_rgb(left).shape == (height, width, 3)
        assert read_rgb(base / "rightImg8bit" / split / city / f"{stem}_rightImg8bit.png").shape
        for kind in ("disparity", "disparity_gt"):
            codes = read_disparity(base / kind / split / city / f"{stem}_disparity.png")
            assert codes.dtype == np.uint16 and codes.shape == (height, width)
            assert 0 < decode_disparity(codes)[1].mean() < 1
        camera = json.loads((base / "camera" / split / city / f"{stem}_camera.json").read_text())
        assert camera["extrinsic"]["baseline"] == BASELINE_M
        assert set(camera["intrinsic"]) >= {"fx", "fy", "u0", "v0"}
        twin = tmp_path / "two" / left.relative_to(base)
        assert twin.read_bytes() == left.read_bytes()  # worker count does not change the output
    assert not list(tmp_path.glob(".tmp-*"))
