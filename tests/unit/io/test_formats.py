"""Every format through ``MapFrame``: codes for the fills, measured pixels kept bit for bit,
the format told by suffix or refused with the --format that reads it; plain .npy maps; depth."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.calibration import StereoCalibration, encode_depth
from depthloop.io.cityscapes import decode_disparity, encode_disparity, encode_png
from depthloop.io.formats import FORMATS, file_format, read_map
from depthloop.io.pfm import encode_pfm
from depthloop.io.plain import read_npy

# one frame: measured values on the 1/256 px grid, holes at False
DISPARITY = np.array([[1.0, 2.5, 0.5], [100.25, 7.0, 3.0]], np.float32)
VALID = np.array([[True, False, True], [False, True, True]])


def stored(name: str) -> np.ndarray:
    """The frame in format ``name``'s own encoding, with that format's hole values."""
    if name == "cityscapes":
        return encode_disparity(DISPARITY, VALID)
    if name == "kitti":
        return np.where(VALID, np.rint(DISPARITY * 256), 0).astype(np.uint16)
    if name == "pfm":
        return np.where(VALID, DISPARITY, np.inf).astype(">f4")
    return np.where(VALID, DISPARITY, np.nan).astype(np.float64)


def write(path, name: str) -> None:
    values = stored(name)
    if name == "npy":
        np.save(path, values)
    else:
        path.write_bytes(encode_pfm(values) if name == "pfm" else encode_png(values))


SUFFIX = {"cityscapes": ".png", "kitti": ".png", "pfm": ".pfm", "npy": ".npy"}


@pytest.mark.parametrize("name", list(FORMATS))
def test_every_format_gives_the_same_codes_and_keeps_measured_pixels(tmp_path, name):
    path = tmp_path / f"map{SUFFIX[name]}"
    write(path, name)
    frame = read_map(path, name)
    # the fills see the same Cityscapes codes whichever format the frame came in
    np.testing.assert_array_equal(frame.codes(), encode_disparity(DISPARITY, VALID))
    nothing_to_fill = frame.filled(frame.codes())
    assert nothing_to_fill.dtype == frame.stored.dtype
    assert nothing_to_fill.tobytes() == frame.stored.tobytes()  # bit-exact, NaN and inf too
    # a fill's values land at the holes only, in the format's encoding
    filled = encode_disparity(np.full(DISPARITY.shape, 5.5, np.float32))
    out = frame.filled(filled)
    assert (out[VALID].tobytes()) == frame.stored[VALID].tobytes()
    disparity, has_value = frame.disparity_of(filled)
    assert has_value.all()
    np.testing.assert_array_equal(disparity[~VALID], 5.5)
    np.testing.assert_array_equal(disparity[VALID], DISPARITY[VALID])


def test_a_filled_zero_stays_a_value_in_formats_where_zero_is_a_hole(tmp_path):
    for name in ("kitti", "npy"):
        path = tmp_path / f"map{SUFFIX[name]}"
        write(path, name)
        frame = read_map(path, name)
        out = frame.filled(encode_disparity(np.zeros(DISPARITY.shape, np.float32)))
        assert FORMATS[name].decode(out)[1].all()


def test_disparity_beyond_the_fills_range_is_refused(tmp_path):
    np.save(tmp_path / "far.npy", np.array([[300.0, 1.0]], np.float32))
    with pytest.raises(DepthloopError, match=r"far\.npy: holds disparities up to 300 px"):
        read_map(tmp_path / "far.npy", "npy").codes()


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (np.zeros((2, 2), np.uint16), r"found uint16 with shape \(2, 2\)"),
        (np.zeros((2, 2, 3), np.float32), r"2-D float disparity map"),
    ],
)
def test_plain_maps_must_be_2d_floats(tmp_path, values, message):
    np.save(tmp_path / "map.npy", values)
    with pytest.raises(DepthloopError, match=rf"map\.npy: .*{message}"):
        read_npy(tmp_path / "map.npy")
    (tmp_path / "text.npy").write_text("not numpy")
    with pytest.raises(DepthloopError, match=r"text\.npy: not a NumPy \.npy array"):
        read_npy(tmp_path / "text.npy")


def test_format_told_by_suffix_or_refused_with_the_format_that_reads_it(tmp_path):
    assert file_format(tmp_path / "a.png", None) == "cityscapes"
    assert file_format(tmp_path / "a.png", "kitti") == "kitti"
    assert file_format(tmp_path / "a.PFM", None) == "pfm"
    write(tmp_path / "map.bin", "pfm")
    with pytest.raises(DepthloopError, match=r"map\.bin: .*cannot be told.*PFM.*--format pfm"):
        file_format(tmp_path / "map.bin", None)
    write(tmp_path / "map.dat", "kitti")
    with pytest.raises(DepthloopError, match=r"like a PNG; give --format cityscapes .* or kitti"):
        file_format(tmp_path / "map.dat", None)
    (tmp_path / "map.txt").write_text("1 2 3")
    with pytest.raises(DepthloopError, match=r"none of PNG, PFM or \.npy"):
        file_format(tmp_path / "map.txt", None)
    write(tmp_path / "wrong.npy", "npy")
    (tmp_path / "wrong.npy").rename(tmp_path / "wrong.png")
    with pytest.raises(DepthloopError, match=r"named \.png but .* NPY .* --format npy"):
        file_format(tmp_path / "wrong.png", None)
    with pytest.raises(DepthloopError, match=r"--format exr: give one of"):
        file_format(tmp_path / "a.png", "exr")


def test_depth_from_each_rig_and_its_encodings(tmp_path):
    source = tmp_path / "calib.txt"
    disparity = np.array([[2.0, 0.0, 10.0]], np.float32)
    has = np.array([[True, True, False]])
    plain = StereoCalibration(1000.0, 0.5, 0.0, source).depth(disparity, has)
    np.testing.assert_array_equal(plain, np.array([[250.0, 0.0, 0.0]], np.float32))
    shifted = StereoCalibration(1000.0, 0.2, 2.0, source).depth(disparity, has)
    np.testing.assert_allclose(shifted, [[50.0, 100.0, 0.0]])  # Z = B f / (d + doffs)
    with pytest.raises(DepthloopError, match=r"calib\.txt: d \+ doffs <= 0 at 2 pixel"):
        StereoCalibration(1000.0, 0.2, -2.0, source).depth(disparity, has)
    png = encode_depth(np.array([[1.2344, 0.0, 70.0]], np.float32), ".png")
    import cv2

    codes = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert codes.dtype == np.uint16 and codes.tolist() == [[1234, 0, 0]]  # mm; 0 none / too far
    assert decode_disparity(np.array([1], np.uint16))[1].all()


def test_an_unknown_format_is_refused_by_name(tmp_path):
    with pytest.raises(DepthloopError, match=r"map\.png: no map format 'tiff'; give one of"):
        read_map(tmp_path / "map.png", "tiff")
