"""``measure_tree`` / ``depthloop measure``: a pair (or a tree of pairs) matched, then filled
with the default fill, written in the chosen format and layout; the matcher's map kept where
asked; bad pairs refused with nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

import depthloop
from depthloop.command.fill import fill_tree
from depthloop.command.measure import measure_tree
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    decode_disparity,
    frame_path,
    read_disparity,
    read_png,
    write_png,
)
from depthloop.io.pfm import read_pfm
from tests.helpers import run_cli, tiny_confidence_table

SHIFT_PX = 6  # the pair's disparity everywhere
SEARCH = 16


def textured_pair(seed: int = 0, width: int = 64, height: int = 40):
    """A random texture seen 6 px apart: right[x] = left[x + 6]."""
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return left, np.roll(left, -SHIFT_PX, axis=1)


@pytest.fixture
def pair(tmp_path):
    left, right = textured_pair()
    write_png(tmp_path / "left.png", left)
    write_png(tmp_path / "right.png", right)
    return tmp_path / "left.png", tmp_path / "right.png"


def test_a_pair_is_matched_then_filled_by_the_default_fill(pair, tmp_path):
    report = measure_tree(
        *pair, tmp_path / "out.pfm", max_disparity=SEARCH, raw=tmp_path / "raw.pfm"
    )
    assert report.method == "stereo_background" and report.frames == 1
    filled, raw = read_pfm(tmp_path / "out.pfm"), read_pfm(tmp_path / "raw.pfm")
    measured = np.isfinite(raw)
    assert measured.mean() > 0.5 and not measured[:, :SHIFT_PX].any()  # the left band: a hole
    np.testing.assert_allclose(raw[measured], SHIFT_PX, atol=0.5)
    assert np.isfinite(filled).all()
    assert filled[measured].tobytes() == raw[measured].tobytes()  # measured pixels as matched
    # the holes are the default fill's of the matcher's map on the same views
    fill_tree(tmp_path / "raw.pfm", tmp_path / "refill.pfm", rgb=pair[0], right=pair[1])
    assert read_pfm(tmp_path / "refill.pfm").tobytes() == filled.tobytes()


@pytest.mark.parametrize("matcher", ["sgbm", "bm", "sgbm8"])
def test_every_matcher_by_name_through_the_command(pair, tmp_path, matcher):
    out = tmp_path / f"{matcher}.png"
    assert run_cli(["measure", *pair, out, "--matcher", matcher, "--max-disparity", SEARCH]) == 0
    disparity, valid = decode_disparity(read_disparity(out))
    assert valid.all()
    assert np.median(disparity) == pytest.approx(SHIFT_PX, abs=0.5)


def test_formats_by_suffix_or_option(pair, tmp_path):
    measure_tree(*pair, tmp_path / "out.npy", max_disparity=SEARCH)
    assert np.load(tmp_path / "out.npy").dtype == np.float32
    measure_tree(*pair, tmp_path / "kitti.png", max_disparity=SEARCH, format="kitti")
    measure_tree(*pair, tmp_path / "cs.png", max_disparity=SEARCH)
    np.testing.assert_array_equal(
        read_png(tmp_path / "kitti.png"), read_disparity(tmp_path / "cs.png") - 1
    )


def test_pairs_of_different_sizes_are_refused_with_nothing_written(tmp_path, capsys):
    left, right = textured_pair()
    write_png(tmp_path / "left.png", left)
    write_png(tmp_path / "right.png", right[:, :-4])
    assert (
        run_cli(["measure", tmp_path / "left.png", tmp_path / "right.png", tmp_path / "o.png"]) == 2
    )
    err = capsys.readouterr().err
    assert "left.png: size 64x40 differs from its right view" in err and "Traceback" not in err
    assert not (tmp_path / "o.png").exists()
    with pytest.raises(DepthloopError, match=r"--matcher census: give one of sgbm, bm, sgbm8"):
        measure_tree(
            tmp_path / "left.png", tmp_path / "right.png", tmp_path / "o.png", matcher="census"
        )
    with pytest.raises(DepthloopError, match=r"--max-disparity 20: give a positive multiple of 16"):
        measure_tree(
            tmp_path / "left.png", tmp_path / "right.png", tmp_path / "o.png", max_disparity=20
        )


def test_trees_of_pairs_keep_their_layout(tmp_path):
    for seed, name in enumerate(("000000_10.png", "000001_10.png")):
        left, right = textured_pair(seed)
        write_png(tmp_path / "kitti" / "image_2" / name, left)
        write_png(tmp_path / "kitti" / "image_3" / name, right)
        write_png(tmp_path / "mb" / f"Scene{seed}" / "im0.png", left)
        write_png(tmp_path / "mb" / f"Scene{seed}" / "im1.png", right)
    report = depthloop.measure_tree(tmp_path / "kitti", None, tmp_path / "k", max_disparity=SEARCH)
    assert report.frames == 2
    assert read_png(tmp_path / "k" / "disp_0" / "000001_10.png").dtype == np.uint16
    measure_tree(tmp_path / "mb", None, tmp_path / "m", max_disparity=SEARCH, raw=tmp_path / "mr")
    assert np.isfinite(read_pfm(tmp_path / "m" / "Scene1" / "disp0.pfm")).all()
    assert not np.isfinite(read_pfm(tmp_path / "mr" / "Scene1" / "disp0.pfm")).all()


def test_a_cityscapes_tree_of_pairs_and_depth_from_its_cameras(pair, tmp_path):
    camera = Camera(0.2, 50.0, 50.0, 32.0, 20.0)
    for number in range(2):
        frame = Frame("test", "city", 0, number)
        left, right = textured_pair(number)
        write_png(frame_path(tmp_path / "cs", "leftImg8bit", frame), left)
        write_png(frame_path(tmp_path / "cs", "rightImg8bit", frame), right)
        path = frame_path(tmp_path / "cs", "camera", frame)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(camera.to_dict()))
    measure_tree(
        tmp_path / "cs", None, tmp_path / "out", max_disparity=SEARCH, depth=tmp_path / "d"
    )
    frame = Frame("test", "city", 0, 1)
    disparity, valid = decode_disparity(
        read_disparity(frame_path(tmp_path / "out", "disparity", frame))
    )
    assert valid.all()
    depth = np.load(tmp_path / "d" / "depth" / "test" / "city" / "city_000000_000001_depth.npy")
    np.testing.assert_allclose(depth, 0.2 * 50.0 / disparity, rtol=1e-5)
    with pytest.raises(DepthloopError, match=r"left\.png: --depth: the pair's depth needs its rig"):
        measure_tree(
            tmp_path / "left.png",
            tmp_path / "right.png",
            tmp_path / "o.npy",
            depth=tmp_path / "d.npy",
        )


def test_a_pair_the_matcher_finds_nothing_in_is_named_and_the_others_written(tmp_path, capsys):
    left, right = textured_pair()
    flat = np.full_like(left, 128)  # no texture: the matcher measures nothing
    for scene, views in (("Good", (left, right)), ("Flat", (flat, flat))):
        write_png(tmp_path / "mb" / scene / "im0.png", views[0])
        write_png(tmp_path / "mb" / scene / "im1.png", views[1])
    code = run_cli(["measure", tmp_path / "mb", tmp_path / "out", "--max-disparity", SEARCH])
    assert code == 1
    assert "Flat/im0.png: has no measured pixel" in capsys.readouterr().err
    assert (tmp_path / "out" / "Good" / "disp0.pfm").is_file()
    assert not (tmp_path / "out" / "Flat").exists()


def test_confidence_as_fill_gives_it(pair, tmp_path):
    table = tiny_confidence_table(tmp_path / "table.json")
    out, confidence = tmp_path / "out.pfm", tmp_path / "confidence.pfm"
    measure_tree(
        *pair, out, max_disparity=SEARCH, confidence=confidence, confidence_table=table,
        raw=tmp_path / "raw.pfm",
    )  # fmt: skip
    measured = np.isfinite(read_pfm(tmp_path / "raw.pfm"))
    values = read_pfm(confidence)
    assert (values[measured] == 1).all() and (values[~measured] < 1).all()
    same = r"o\.pfm: is, holds or lies inside .*give the raw its own path"
    with pytest.raises(DepthloopError, match=same):
        measure_tree(*pair, tmp_path / "o.pfm", raw=tmp_path / "o.pfm", max_disparity=SEARCH)
