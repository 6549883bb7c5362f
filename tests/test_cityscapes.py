"""Cityscapes layout, encoding, camera files, resizing and the bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    decode_disparity,
    discover_frames,
    encode_disparity,
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
    resize_disparity,
    write_frame_index,
    write_png,
)


@pytest.mark.parametrize(
    ("disparity", "code"),
    [
        (0.0, 1),
        (1.0, 257),
        (0.5, 129),
        (100.25, 25665),
        (-0.1, 0),
        (float("nan"), 0),
        (300.0, 65535),
    ],
)
def test_encode_table(disparity, code):
    assert encode_disparity(np.array([disparity]))[0] == code


def test_every_code_round_trips():
    codes = np.arange(0, 65536, dtype=np.uint16)
    disparity, valid = decode_disparity(codes)
    assert not valid[0] and valid[1:].all()
    assert disparity[0] == 0.0 and disparity[1] == 0.0  # p = 1 is a valid zero disparity
    np.testing.assert_array_equal(encode_disparity(disparity, valid), codes)


def test_png_round_trip_and_errors(tmp_path):
    codes = np.array([[0, 1, 2], [300, 65535, 7]], dtype=np.uint16)
    write_png(tmp_path / "d.png", codes)
    np.testing.assert_array_equal(read_disparity(tmp_path / "d.png"), codes)
    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[..., 0] = 200  # red stays red through the BGR file
    write_png(tmp_path / "rgb.png", rgb)
    assert read_rgb(tmp_path / "rgb.png")[0, 0].tolist() == [200, 0, 0]

    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(DepthloopError, match=r"cut\.png: truncated PNG"):
        read_disparity(tmp_path / "cut.png")
    (tmp_path / "junk.png").write_bytes(b"hello, not an image")
    with pytest.raises(DepthloopError, match=r"junk\.png: not a PNG file"):
        read_disparity(tmp_path / "junk.png")
    with pytest.raises(DepthloopError, match=r"rgb\.png: expected a 16-bit single-channel"):
        read_disparity(tmp_path / "rgb.png")
    write_png(tmp_path / "gray8.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(DepthloopError, match=r"found uint8 with shape \(4, 4\)"):
        read_disparity(tmp_path / "gray8.png")
    with pytest.raises(DepthloopError, match=r"absent\.png: missing"):
        read_rgb(tmp_path / "absent.png")


def test_camera_json_round_trip_and_scale(tmp_path):
    camera = Camera(0.209, 2262.0, 2265.0, 1096.0, 513.0)
    path = tmp_path / "camera.json"
    import json

    path.write_text(json.dumps(camera.to_dict()))
    assert Camera.from_json(path) == camera
    half = camera.scaled(0.5, 0.25)
    assert (half.fx, half.fy, half.u0, half.v0, half.baseline) == (
        1131.0,
        566.25,
        548.0,
        128.25,
        0.209,
    )
    path.write_text('{"intrinsic": {}}')
    with pytest.raises(DepthloopError, match="camera JSON lacks"):
        Camera.from_json(path)


def test_resize_scales_values_and_never_blends_holes():
    disparity = np.full((8, 16), 10.0, np.float32)
    valid = np.ones((8, 16), bool)
    valid[:, 8:] = False  # right half is a hole
    codes = encode_disparity(disparity, valid)
    for mode in ("nearest", "linear"):
        half = resize_disparity(codes, 8, 4, mode)
        d, v = decode_disparity(half)
        assert v[:, :3].all() and not v[:, 5:].any()
        np.testing.assert_allclose(d[v], 5.0, atol=1 / 256)  # half the width: half the disparity
    double = resize_disparity(codes, 32, 16, "linear")
    d, v = decode_disparity(double)
    np.testing.assert_allclose(d[v], 20.0, atol=1 / 256)  # no hole value blended in
    assert not v[:, 16:].any()


def test_discover_frames_and_index(tiny_tree, tmp_path):
    root, frames = tiny_tree
    found = discover_frames(root, ["train", "val", "test"])
    assert found == frames
    write_frame_index(tmp_path / "frames.csv", found)
    assert read_frame_index(tmp_path / "frames.csv") == found
    assert read_frame_index(tmp_path / "frames.csv", ["test"]) == [
        f for f in found if f.split == "test"
    ]


def test_discover_frames_errors(tiny_tree, tmp_path):
    root, frames = tiny_tree
    with pytest.raises(DepthloopError, match="not a Cityscapes layout"):
        discover_frames(tmp_path, ["train"])
    with pytest.raises(DepthloopError, match="split 'nope' has no"):
        discover_frames(root, ["nope"])
    frame_path(root, "disparity", frames[1]).unlink()
    with pytest.raises(
        DepthloopError, match=f"frame {frames[1].stem} has a left image but no disparity"
    ):
        discover_frames(root, ["train"])
    frame_path(root, "camera", frames[0]).unlink()
    with pytest.raises(DepthloopError, match="no camera file"):
        discover_frames(root, ["train"])


def test_frame_stem_round_trip():
    frame = Frame("val", "frankfurt", 12, 345)
    assert frame.stem == "frankfurt_000012_000345"
    assert Frame.from_stem("val", frame.stem) == frame
    with pytest.raises(DepthloopError):
        Frame.from_stem("val", "not-a-frame")
