"""KITTI maps (uint16 256 d), their calibration and tree layout, and the bad-input errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.io.kitti import (
    cityscapes_to_kitti,
    decode_kitti,
    discover_kitti,
    encode_kitti,
    kitti_to_cityscapes,
    read_kitti_calibration,
    read_kitti_disparity,
)

# KITTI 2015's calib_cam_to_cam.txt rows for the colour pair (the devkit's layout)
P_02 = "7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 0"
P_03 = "7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936 0 0 1 0"
CALIBRATION = (
    "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
    f"P_rect_02: {P_02}\nP_rect_03: {P_03}\n"
)


def kitti_png(path, codes: np.ndarray) -> None:
    """A KITTI map written as the devkit writes it: the uint16 codes as a 16-bit PNG."""
    ok, data = cv2.imencode(".png", codes)
    assert ok
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.tobytes())


def test_encoding_table():
    codes = np.array([[0, 1, 256], [257, 25665, 65535]], np.uint16)
    disparity, valid = decode_kitti(codes)
    assert valid.tolist() == [[False, True, True], [True, True, True]]
    np.testing.assert_array_equal(disparity, codes / np.float32(256))
    np.testing.assert_array_equal(encode_kitti(disparity[valid]), codes[valid])
    assert encode_kitti(np.array([0.0]))[0] == 1  # a filled value never reads back as a hole


def test_png_round_trip_is_bit_exact(tmp_path):
    codes = np.random.default_rng(0).integers(0, 65536, (5, 7)).astype(np.uint16)
    kitti_png(tmp_path / "000000_10.png", codes)
    np.testing.assert_array_equal(read_kitti_disparity(tmp_path / "000000_10.png"), codes)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((4, 5), np.uint8), r"16-bit PNG .* uint8 \(8-bit"),
        (np.zeros((4, 5, 3), np.uint16), r"one channel, this PNG has 3"),
        (np.zeros((4, 5, 3), np.uint8), r"one channel, this PNG has 3"),
    ],
)
def test_bad_maps_are_refused(tmp_path, image, message):
    kitti_png(tmp_path / "map.png", image)
    with pytest.raises(DepthloopError, match=rf"map\.png: .*{message}"):
        read_kitti_disparity(tmp_path / "map.png")


def test_calibration_gives_focal_and_baseline(tmp_path):
    (tmp_path / "calib_cam_to_cam.txt").write_text(CALIBRATION)
    rig = read_kitti_calibration(tmp_path / "calib_cam_to_cam.txt")
    assert rig.focal_px == pytest.approx(721.5377)
    assert rig.baseline_m == pytest.approx((44.85728 + 339.5242) / 721.5377)
    assert rig.doffs_px == 0
    # KITTI 2012's per-frame rows are named P2 / P3
    short = CALIBRATION.replace("P_rect_02", "P2").replace("P_rect_03", "P3")
    (tmp_path / "000000.txt").write_text(short)
    assert read_kitti_calibration(tmp_path / "000000.txt").focal_px == rig.focal_px


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("calib_time: now\n", r"lacks the colour cameras' projections"),
        (CALIBRATION.replace("-3.395242e+02 ", ""), r"P_rect_03 holds 11 numbers"),
        (CALIBRATION.replace("-3.395242e+02", "4.485728e+01"), r"the baseline must be .* > 0"),
    ],
)
def test_bad_calibration_is_refused(tmp_path, text, message):
    (tmp_path / "calib.txt").write_text(text)
    with pytest.raises(DepthloopError, match=rf"calib\.txt: .*{message}"):
        read_kitti_calibration(tmp_path / "calib.txt")


def test_tree_lists_frames_by_maps_with_their_calibration(tmp_path):
    for name in ("000000_10.png", "000001_10.png"):
        kitti_png(tmp_path / "disp_noc_0" / name, np.ones((2, 2), np.uint16))
    (tmp_path / "image_2").mkdir()
    (tmp_path / "calib_cam_to_cam").mkdir()
    (tmp_path / "calib_cam_to_cam" / "000001.txt").write_text(CALIBRATION)
    frames = discover_kitti(tmp_path)
    assert [frame.name for frame in frames] == ["000000_10.png", "000001_10.png"]
    assert frames[0].calibration is None
    assert frames[1].calibration == tmp_path / "calib_cam_to_cam" / "000001.txt"
    assert frames[1].right == tmp_path / "image_3" / "000001_10.png"
    (tmp_path / "calib_cam_to_cam.txt").write_text(CALIBRATION)  # one file for the whole tree
    assert discover_kitti(tmp_path)[0].calibration == tmp_path / "calib_cam_to_cam.txt"
    with pytest.raises(DepthloopError, match=r"mine: missing; --maps names a folder"):
        discover_kitti(tmp_path, maps="mine")
    with pytest.raises(DepthloopError, match=r"not a KITTI tree"):
        discover_kitti(tmp_path / "image_2")


def test_integer_conversions_agree_with_the_float_encodings_at_every_code():
    codes = np.arange(65536, dtype=np.uint16)
    disparity, valid = decode_kitti(codes)
    expected = encode_disparity(disparity, valid)  # 256 d + 1, clipped at the top code
    np.testing.assert_array_equal(kitti_to_cityscapes(codes), expected)
    cityscapes = codes[1:]
    back = encode_kitti(decode_disparity(cityscapes)[0])
    np.testing.assert_array_equal(cityscapes_to_kitti(cityscapes), back)


def test_kitti_2012_colour_views_are_read(tmp_path):
    kitti_png(tmp_path / "disp_occ" / "000000_10.png", np.ones((2, 2), np.uint16))
    (tmp_path / "colored_0").mkdir()
    (frame,) = discover_kitti(tmp_path)
    assert frame.left == tmp_path / "colored_0" / "000000_10.png"
    assert frame.right == tmp_path / "colored_1" / "000000_10.png"
