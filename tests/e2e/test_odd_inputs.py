"""Odd inputs and arguments of the command: file names that are not UTF-8, a PNG whose header
claims a huge image, bytes after IEND, image data that cannot be decoded, a missing, non-PNG or
8-bit map, hidden folders and names that are not Cityscapes' in a tree, a split that is a path or
is listed twice, --rgb for a model that does not read it, an export size beyond the limit: each
is read as it should be or refused with one line that names the file and the fix, the user's
folder unchanged.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from depthloop.io.cityscapes import Frame, frame_path, read_disparity, write_png
from depthloop.io.temporaries import TMP_PREFIX
from tests.helpers import (
    BAD_NAME,
    CASE_TIMEOUT_S,
    ForkedRun,
    assert_refused,
    forkserver,
    model,
    non_utf8_city,
    one_disparity,
    refuse_case,
    shown,
    snapshot,
    tree,
)

FORKSERVER = forkserver(["depthloop.cli", "depthloop.network.export", "tests.helpers"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ----------------------------------------------------------------- names that are not UTF-8


def test_single_file_with_a_non_utf8_name_is_filled(work, tmp_path):
    source = work / f"{BAD_NAME}.png"
    source.write_bytes(one_disparity(work).read_bytes())
    out = work / f"{BAD_NAME}_filled.png"
    result = Run(["fill", source, out, "--model", model(work)], work, tmp_path)
    assert result.wait() == 0, result.output
    measured, filled = read_disparity(source), read_disparity(out)
    np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
    assert f"into {shown(out)}" in result.last_line
    assert [p for p in work.iterdir() if p.name.startswith(TMP_PREFIX)] == []


def test_tree_with_a_non_utf8_name_is_refused(work, tmp_path):
    bad = non_utf8_city(tree(work))
    argv = ["fill", tree(work), work / "out", "--model", model(work)]
    refuse_case(work, tmp_path, argv, bad, "name is not valid UTF-8; rename it")


# ------------------------------------------------------------------------------------- PNGs


def test_png_header_claiming_a_huge_image_is_refused(work, tmp_path):
    source = work / "huge.png"
    data = bytearray(one_disparity(work).read_bytes())
    data[16:24] = (40000).to_bytes(4, "big") * 2  # IHDR width and height
    source.write_bytes(bytes(data))
    argv = ["fill", source, work / "out.png", "--model", model(work)]
    refuse_case(work, tmp_path, argv, source, "PNG header claims 40000x40000 pixels")


def test_png_with_bytes_after_iend_is_read(work, tmp_path):
    source = work / "trailing.png"
    source.write_bytes(one_disparity(work).read_bytes() + b"\0" * 100)
    result = Run(["fill", source, work / "out.png", "--method", "nearest"], work, tmp_path)
    assert result.wait() == 0, result.output


def test_undecodable_png_prints_no_libpng_line(work, tmp_path):
    """A PNG whose chunks pass their CRC but whose image data is garbage: libpng's own
    'libpng error' line stayed on stderr above ours."""
    import struct
    import zlib

    source = work / "garbage.png"
    data = bytearray(one_disparity(work).read_bytes())
    start = data.index(b"IDAT")
    (length,) = struct.unpack(">I", data[start - 4 : start])
    data[start + 6 : start + 4 + length] = b"\xab" * (length - 2)  # zlib header kept
    crc = zlib.crc32(bytes(data[start : start + 4 + length]))
    data[start + 4 + length : start + 8 + length] = crc.to_bytes(4, "big")
    source.write_bytes(bytes(data))
    argv = ["fill", source, work / "out.png", "--method", "nearest"]
    result = refuse_case(work, tmp_path, argv, source, "could not be decoded")
    assert "libpng" not in result.output


def _missing(path: Path) -> None:
    path.unlink()


def _not_png(path: Path) -> None:
    path.write_bytes(b"GIF89a")


def _eight_bit(path: Path) -> None:
    write_png(path, np.zeros((16, 32, 3), np.uint8))


@pytest.mark.parametrize(
    ("damage", "fix"),
    [
        (_missing, "missing; check the path"),
        (_not_png, "wrong signature); convert it to PNG"),
        (_eight_bit, "save the map as uint16 codes"),
    ],
)
def test_unreadable_input_messages_say_the_fix(work, tmp_path, damage, fix):
    source = work / "input.png"
    source.write_bytes(one_disparity(work).read_bytes())
    damage(source)
    argv = ["fill", source, work / "out.png", "--method", "nearest"]
    refuse_case(work, tmp_path, argv, source, fix)


# ------------------------------------------------------------------------------------ trees


@pytest.mark.parametrize("hidden", ["leftImg8bit/.ipynb_checkpoints", "leftImg8bit/test/.ipynb"])
def test_hidden_folders_in_a_tree_are_skipped(work, tmp_path, hidden):
    folder = tree(work) / hidden
    folder.mkdir()
    (folder / "city1_000000_000000-checkpoint_leftImg8bit.png").write_bytes(b"not an image")
    result = Run(["fill", tree(work), work / "out", "--method", "nearest"], work, tmp_path)
    assert result.wait() == 0, result.output
    assert len(list((work / "out").rglob("*_disparity.png"))) == 4


def test_frame_name_that_is_not_cityscapes_names_the_file_and_the_fix(work, tmp_path):
    left = frame_path(tree(work), "leftImg8bit", Frame("test", "city1", 0, 0))
    bad = left.with_name("city1_0_0_leftImg8bit.png")
    left.rename(bad)
    argv = ["fill", tree(work), work / "out", "--method", "nearest"]
    result = refuse_case(work, tmp_path, argv, bad, "not a Cityscapes frame name")
    assert "rename the file or move it out of the tree" in result.last_line


# -------------------------------------------------------------------------------- arguments


@pytest.mark.parametrize("command", ["fill", "predict"])
@pytest.mark.parametrize("split", ["ABSOLUTE", "../cityscapes/leftImg8bit/test", "test/city1"])
def test_split_that_is_a_path_is_refused(work, tmp_path, command, split):
    if split == "ABSOLUTE":
        split = str(tree(work) / "leftImg8bit" / "test")  # fill once wrote into the source tree
    flag = ["--model", model(work)] if command == "fill" else ["--loop-model", model(work, "unet")]
    argv = [command, tree(work), work / "out", *flag, "--splits", split]
    refuse_case(work, tmp_path, argv, tree(work) / "leftImg8bit", f"split {split!r} is not a")


def test_fill_refuses_a_split_listed_twice(work, tmp_path):
    argv = ["fill", tree(work), work / "out", "--method", "nearest", "--splits", "test", "test"]
    refuse_case(work, tmp_path, argv, tree(work) / "leftImg8bit", "--splits lists test twice")


def test_rgb_for_a_model_that_does_not_read_it_is_refused(work, tmp_path):
    rgb = frame_path(tree(work), "leftImg8bit", Frame("test", "city1", 0, 0))
    argv = ["fill", one_disparity(work), work / "out.png", "--model", model(work), "--rgb", rgb]
    refuse_case(work, tmp_path, argv, rgb, "does not read RGB; drop --rgb")


@pytest.mark.parametrize(
    "size", [["--width", "99999999999"], ["--width", "20000", "--height", "20000"]]
)
def test_export_onnx_refuses_a_size_beyond_the_limit(work, tmp_path, size):
    out = work / "big.onnx"
    before = snapshot(work)
    argv = ["export-onnx", work / "models" / "completion.pt", out, *size]
    assert_refused(Run(argv, work, tmp_path), 2, out, "is beyond the limit of 8192 px a side")
    assert snapshot(work) == before
