"""Cityscapes layout, encoding, camera files, resizing and the bad-input errors."""

from __future__ import annotations

import os
import re
import threading

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    _quiet_stderr,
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
    assert disparity.dtype == np.float32 and not np.signbit(disparity).any()  # no -0.0
    exact = (codes[1:].astype(np.float64) - 1.0) / 256.0  # every code's d, exact in float32
    np.testing.assert_array_equal(disparity[1:], exact.astype(np.float32))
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


PNG_ARRAYS = {
    "codes": np.random.default_rng(0).integers(0, 65536, (31, 47), dtype=np.uint16),
    "holes": np.where(np.random.default_rng(1).random((16, 16)) < 0.5, 0, 300).astype(np.uint16),
    "rgb": np.random.default_rng(2).integers(0, 256, (9, 13, 3), dtype=np.uint8),
    "one_pixel": np.array([[7]], dtype=np.uint16),
}


@pytest.mark.parametrize("name", PNG_ARRAYS)
def test_png_bytes_equal_what_cv2_imwrite_wrote(tmp_path, name):
    """write_png goes through cv2.imencode and a Python file: the bytes of the old cv2.imwrite."""
    import cv2

    image = PNG_ARRAYS[name]
    reference = tmp_path / "imwrite.png"
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    assert cv2.imwrite(str(reference), bgr)
    write_png(tmp_path / "ours.png", image)
    assert (tmp_path / "ours.png").read_bytes() == reference.read_bytes()
    read = read_rgb if image.ndim == 3 else read_disparity
    np.testing.assert_array_equal(read(tmp_path / "ours.png"), image)


def test_png_with_a_name_that_is_not_utf8_round_trips(tmp_path):
    import os

    path = tmp_path / os.fsdecode(b"bad\xffname.png")
    codes = PNG_ARRAYS["codes"]
    write_png(path, codes)
    np.testing.assert_array_equal(read_disparity(path), codes)


@pytest.mark.parametrize(
    ("section", "key", "value", "problem"),
    [
        ("extrinsic", "baseline", 0.0, "extrinsic.baseline must be a finite number > 0"),
        ("extrinsic", "baseline", -0.2, "extrinsic.baseline must be a finite number > 0"),
        ("intrinsic", "fx", float("nan"), "intrinsic.fx must be a finite number > 0, found nan"),
        ("intrinsic", "fy", float("inf"), "intrinsic.fy must be a finite number > 0, found inf"),
        ("intrinsic", "u0", float("nan"), "intrinsic.u0 must be a finite number, found nan"),
    ],
)
def test_camera_json_with_impossible_values_is_refused(tmp_path, section, key, value, problem):
    import json

    data = Camera(0.209, 2262.0, 2262.0, 1024.0, 512.0).to_dict()
    data[section][key] = value
    path = tmp_path / "x_camera.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DepthloopError, match=re.escape(f"{path}: {problem}")):
        Camera.from_json(path)


@pytest.mark.parametrize("split", ["/abs/folder", "../up", "a/b", ".", "", "test/"])
def test_split_must_be_a_folder_name(tiny_tree, split):
    root, _ = tiny_tree
    with pytest.raises(DepthloopError, match=f"split {re.escape(repr(split))} is not a folder"):
        discover_frames(root, [split])


def _fd2_identity() -> tuple[int, int]:
    status = os.fstat(2)
    return status.st_dev, status.st_ino


def test_overlapping_quiet_decodes_restore_stderr():
    """Two threads decoding at once (the reader and a Dask worker's other thread): the first
    in redirects fd 2, the last out restores it, whatever order they leave in. Each saving and
    restoring fd 2 on its own left it at /dev/null after such an overlap."""
    before = _fd2_identity()
    null = os.stat(os.devnull)
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()
    seen: dict[str, tuple[int, int]] = {}

    def first() -> None:
        with _quiet_stderr():
            first_in.set()
            second_in.wait(5)
            seen["first"] = _fd2_identity()
        first_out.set()  # leaves while the second is still inside

    def second() -> None:
        first_in.wait(5)
        with _quiet_stderr():
            second_in.set()
            first_out.wait(5)
            seen["second, after the first left"] = _fd2_identity()

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(10)
    null_fd = (null.st_dev, null.st_ino)
    assert seen == {"first": null_fd, "second, after the first left": null_fd}
    assert _fd2_identity() == before
