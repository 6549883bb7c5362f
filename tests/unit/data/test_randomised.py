"""Domain-randomised scenes: deterministic, consistent views, wide disparity ranges, SGBM holes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from depthloop.data.synthetic.randomised import (
    PHOTOS,
    RandomisedRanges,
    Surface,
    render_randomised_frame,
    search_range,
    surface_albedo,
)
from depthloop.io.cityscapes import (
    Camera,
    decode_disparity,
    discover_frames,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
)
from depthloop.pipeline.synthesize_randomised import synthesize_randomised
from depthloop.stereo.matcher import measure_disparity

SIZE = (160, 96)  # width, height: SGBM windows still behave, renders take a fraction of a second
RANGES = RandomisedRanges(
    fx_px=(80.0, 320.0),
    baseline_m=(0.05, 0.5),
    nearest_disparity_px=(8.0, 40.0),
    background_disparity_px=(1.0, 4.0),
    objects=(3, 6),
    plain_probability=0.2,
)
MARGIN_PX = 2.0
SEEDS = range(6)


@pytest.fixture(scope="module")
def frames():
    return [render_randomised_frame(seed, *SIZE, RANGES) for seed in SEEDS]


def warp_right_to_left(right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """Sample the right view at u - d (bilinear): the left view where d is right."""
    height, width = disparity.shape
    map_x = (np.arange(width)[None, :] - disparity).astype(np.float32)
    map_y = np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], map_x.shape).copy()
    return cv2.remap(right.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)


def test_same_seed_same_bytes_other_seed_other_scene_and_rig(frames):
    again = render_randomised_frame(SEEDS[0], *SIZE, RANGES)
    first, other = frames[0], frames[1]
    assert again.stereo.left.tobytes() == first.stereo.left.tobytes()
    assert again.stereo.right.tobytes() == first.stereo.right.tobytes()
    assert again.stereo.disparity_gt.tobytes() == first.stereo.disparity_gt.tobytes()
    assert again.camera == first.camera
    assert np.abs(first.stereo.left.astype(int) - other.stereo.left).mean() > 5
    assert len({f.camera.fx for f in frames}) == len(frames)
    assert len({f.camera.baseline for f in frames}) == len(frames)


def test_right_view_is_left_warped_by_ground_truth(frames):
    for frame in frames:
        stereo = frame.stereo
        visible = stereo.gt_valid & ~stereo.occluded
        visible[:, :2] = visible[:, -2:] = False
        # object borders blend two surfaces in one pixel: judge surfaces, not their edges
        edges = cv2.dilate(
            (np.abs(cv2.Laplacian(stereo.disparity_gt, cv2.CV_32F)) > 0.5).astype(np.uint8),
            np.ones((3, 3)),
        )
        visible &= edges == 0
        assert visible.mean() > 0.3
        left = stereo.left.astype(np.float32)
        error = np.abs(warp_right_to_left(stereo.right, stereo.disparity_gt) - left).mean(axis=2)
        shifted = warp_right_to_left(stereo.right, stereo.disparity_gt + 1.5)
        off = np.abs(shifted - left).mean(axis=2)
        assert np.median(error[visible]) < 3.0  # sensor noise of two views, resampling
        assert error[visible].mean() < 2 * off[visible].mean() / 3


def test_disparities_span_the_drawn_ranges(frames):
    low, high = RANGES.nearest_disparity_px
    largest = [float(f.stereo.disparity_gt.max()) for f in frames]
    for frame, top in zip(frames, largest, strict=True):
        stereo = frame.stereo
        assert top <= high + 1e-3  # the nearest point is placed at the drawn disparity, at most
        assert top >= 0.5 * low
        # the far plane: down to about a pixel, never a negative or zero disparity where valid
        assert stereo.disparity_gt[stereo.gt_valid].min() < 0.5 * top
        assert stereo.disparity_gt[stereo.gt_valid].min() > 0.2 * RANGES.background_disparity_px[0]
    assert max(largest) > 2 * min(largest)  # frames differ widely in their disparity range


def test_search_range_is_the_smallest_multiple_of_16_covering_the_frame():
    assert search_range(np.array([[0.0, 13.9]]), 2.0) == 16
    assert search_range(np.array([[0.0, 14.5]]), 2.0) == 32
    assert search_range(np.array([[0.0, 61.0]]), 2.0) == 64
    assert search_range(np.zeros((2, 2)), 0.0) == 16


def test_sgbm_holes_include_a_left_band_as_wide_as_the_search_range(frames):
    inner_holes = []
    for frame in frames:
        stereo = frame.stereo
        band = search_range(stereo.disparity_gt, MARGIN_PX)
        _, valid = measure_disparity(stereo.left, stereo.right, band, 5)
        assert not valid[:, : band - 1].any()  # no match possible left of the search range
        assert valid[:, band + 8 :].mean() > 0.2
        inner_holes.append(1 - valid[:, band + 8 :].mean())
    # right of the band: SGBM's own holes (occlusion, textureless, uniqueness) remain
    assert np.mean(inner_holes) > 0.1


def test_textures_are_real_photo_crops_and_plain_surfaces_are_flat():
    astronaut = PHOTOS.index("astronaut")
    common = dict(
        texel_m=0.01,
        angle=0.0,
        offset=(100.0, 50.0),
        gain=np.ones(3),
        saturation=1.0,
        color=np.full(3, 0.4),
    )
    s, t = np.meshgrid(np.arange(64) * 0.01, np.arange(64) * 0.01)
    photo = surface_albedo(Surface(photo=astronaut, **common), s.ravel(), t.ravel())
    plain = surface_albedo(Surface(photo=-1, **common), s.ravel(), t.ravel())
    # the crop follows the photograph: it correlates with the astronaut's own pixels there
    import skimage.data

    reference = skimage.data.astronaut()[50:114, 100:164].astype(float).mean(axis=2).ravel()
    assert np.corrcoef(photo.mean(axis=1), reference)[0, 1] > 0.8
    assert photo.std(axis=0).min() > 0.05
    assert plain.std(axis=0).max() < 0.01


def test_stage_writes_a_cityscapes_tree_read_back_by_the_readers(tmp_path):
    splits = {"train": 2, "val": 1}
    kwargs = dict(
        width=SIZE[0],
        height=SIZE[1],
        seed=3,
        ranges=RANGES,
        search_margin_px=MARGIN_PX,
        block_size=5,
    )
    summary = synthesize_randomised(tmp_path / "one", splits, workers=1, **kwargs)
    assert summary["frames"] == 3
    assert 0 < summary["invalid_fraction"] < 1
    root = tmp_path / "one"
    frames = discover_frames(root, list(splits), ("leftImg8bit", "rightImg8bit", "disparity"))
    assert read_frame_index(root / "frames.csv") == frames
    focal_lengths = set()
    for frame in frames:
        assert read_rgb(frame_path(root, "leftImg8bit", frame)).shape == (SIZE[1], SIZE[0], 3)
        measured, valid = decode_disparity(read_disparity(frame_path(root, "disparity", frame)))
        truth, gt_valid = decode_disparity(read_disparity(frame_path(root, "disparity_gt", frame)))
        assert 0 < valid.mean() < 1 and gt_valid.mean() > 0.5
        assert np.median(np.abs(measured - truth)[valid & gt_valid]) < 0.5
        camera = Camera.from_json(frame_path(root, "camera", frame))
        assert camera.u0 == SIZE[0] / 2 and RANGES.fx_px[0] <= camera.fx <= RANGES.fx_px[1]
        focal_lengths.add(camera.fx)
    assert len(focal_lengths) == len(frames)  # each frame has its own rig
    assert not list(tmp_path.glob(".tmp-*"))
