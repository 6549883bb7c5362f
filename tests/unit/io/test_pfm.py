"""PFM maps: both byte orders, rows bottom to top, inf holes, bit-exact round trips, errors."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.io.pfm import decode_pfm, encode_pfm, read_pfm, write_pfm

# a 3x2 map, top row first: inf a hole (Middlebury), NaN and a negative value holes too
TOP_FIRST = [[1.5, float("inf"), 3.25], [0.0, 255.75, float("nan")]]


def pfm_bytes(rows, scale: float) -> bytes:
    """A PFM file written by hand: header, then the rows bottom to top in the scale's order."""
    order = "<" if scale < 0 else ">"
    height, width = len(rows), len(rows[0])
    data = b"".join(struct.pack(f"{order}{width}f", *row) for row in reversed(rows))
    return f"Pf\n{width} {height}\n{scale}\n".encode() + data


@pytest.mark.parametrize("scale", [-1.0, 1.0, -0.5, 2.0])
def test_reads_both_byte_orders_top_row_first(tmp_path, scale):
    path = tmp_path / "disp0.pfm"
    path.write_bytes(pfm_bytes(TOP_FIRST, scale))
    values = read_pfm(path)
    assert values.shape == (2, 3)
    assert values.dtype.byteorder in (("<", "=") if scale < 0 else (">",))
    expected = np.array(TOP_FIRST, np.float32)
    np.testing.assert_array_equal(values, expected)  # the scale's magnitude is not applied
    disparity, valid = decode_pfm(values)
    assert valid.tolist() == [[True, False, True], [True, True, False]]
    assert disparity[0, 1] == 0 and disparity[1, 1] == 255.75


@pytest.mark.parametrize("scale", [-1.0, 1.0])
def test_round_trip_is_bit_exact(tmp_path, scale):
    original = pfm_bytes(TOP_FIRST, scale)
    (tmp_path / "in.pfm").write_bytes(original)
    write_pfm(tmp_path / "out.pfm", read_pfm(tmp_path / "in.pfm"))
    assert (tmp_path / "out.pfm").read_bytes() == original
    assert encode_pfm(read_pfm(tmp_path / "in.pfm")) == original


def test_header_on_one_line_reads(tmp_path):
    data = pfm_bytes(TOP_FIRST, -1.0).replace(b"Pf\n3 2\n", b"Pf 3 2 ")
    (tmp_path / "a.pfm").write_bytes(data)
    np.testing.assert_array_equal(read_pfm(tmp_path / "a.pfm"), np.array(TOP_FIRST, np.float32))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"P5\n3 2\n255\n" + bytes(6), r"broken PFM header: starts with 'P5'"),
        (b"PF\n3 2\n-1\n" + bytes(72), r"three-channel PFM"),
        (b"Pf\nthree 2\n-1\n" + bytes(24), r"width, height and scale must be numbers"),
        (b"Pf\n3 2\n0\n" + bytes(24), r"non-zero scale"),
        (b"Pf\n3", r"broken PFM header"),
        (b"Pf\n3 2\n-1\n" + bytes(20), r"says 3x2 .* 24 bytes .* holds 20"),
        (b"Pf\n3 2\n-1\n" + bytes(28), r"holds 28"),
    ],
)
def test_bad_files_are_refused_by_name(tmp_path, data, message):
    path = tmp_path / "bad.pfm"
    path.write_bytes(data)
    with pytest.raises(DepthloopError, match=rf"bad\.pfm: .*{message}"):
        read_pfm(path)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(DepthloopError, match=r"none\.pfm: missing"):
        read_pfm(tmp_path / "none.pfm")
