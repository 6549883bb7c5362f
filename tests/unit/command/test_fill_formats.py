"""``fill_tree`` / ``depthloop fill`` on every layout and format: the output keeps the input's
format and layout, measured pixels bit for bit, the default fill's holes the same whichever
format the frame came in, metric depth from each frame's own calibration, bad input refused
with nothing written."""

from __future__ import annotations

import json
import re
import struct

import numpy as np
import pytest

from depthloop.command.fill import fill_tree
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
    encode_png,
    frame_path,
    read_disparity,
    read_png,
    write_png,
)
from depthloop.io.guards import MARKER
from depthloop.io.pfm import read_pfm
from tests.helpers import TINY_CAMERA, run_cli, tiny_confidence_table, tiny_frame_arrays

SEEDS = (0, 1)
KITTI_NAMES = ("000000_10.png", "000001_10.png")
FOCAL, BASELINE = 53.0, 0.209  # the tiny camera's, as KITTI and Middlebury write it
P_02 = f"{FOCAL} 0 24 {FOCAL * 0.06} 0 {FOCAL} 16 0 0 0 1 0"
P_03 = f"{FOCAL} 0 24 {FOCAL * (0.06 - BASELINE)} 0 {FOCAL} 16 0 0 0 1 0"
DOFFS = 1.5
MIDDLEBURY_CALIB = (
    f"cam0=[{FOCAL} 0 24; 0 {FOCAL} 16; 0 0 1]\ncam1=[{FOCAL} 0 25.5; 0 {FOCAL} 16; 0 0 1]\n"
    f"doffs={DOFFS}\nbaseline={BASELINE * 1000}\nwidth=48\nheight=32\nndisp=16\n"
)


def frame(seed: int):
    """(left, right, Cityscapes codes): a right view that is the left one shifted by 2 px."""
    rgb, codes, _ = tiny_frame_arrays(seed)
    return rgb, np.roll(rgb, -2, axis=1), codes


def kitti_codes(codes: np.ndarray) -> np.ndarray:
    """The same measurements in KITTI's encoding: 256 d = the Cityscapes code - 1."""
    return np.where(codes > 0, codes.astype(np.int64) - 1, 0).astype(np.uint16)


def pfm_bytes(values: np.ndarray, little: bool = True) -> bytes:
    """A PFM file written by hand: rows bottom to top, inf at the holes."""
    height, width = values.shape
    order = "<" if little else ">"
    rows = b"".join(struct.pack(f"{order}{width}f", *row) for row in values[::-1])
    return f"Pf\n{width} {height}\n{-1.0 if little else 1.0}\n".encode() + rows


def float_map(codes: np.ndarray, hole: float) -> np.ndarray:
    disparity, valid = decode_disparity(codes)
    return np.where(valid, disparity, hole).astype(np.float32)


@pytest.fixture
def cityscapes(tmp_path):
    root = tmp_path / "cityscapes"
    for seed in SEEDS:
        left, right, codes = frame(seed)
        stem = Frame("test", "city", 0, seed)
        write_png(frame_path(root, "leftImg8bit", stem), left)
        write_png(frame_path(root, "rightImg8bit", stem), right)
        write_png(frame_path(root, "disparity", stem), codes)
        camera = frame_path(root, "camera", stem)
        camera.parent.mkdir(parents=True, exist_ok=True)
        camera.write_text(json.dumps(TINY_CAMERA.to_dict()))
    return root


@pytest.fixture
def kitti(tmp_path):
    root = tmp_path / "kitti" / "training"
    for seed, name in zip(SEEDS, KITTI_NAMES, strict=True):
        left, right, codes = frame(seed)
        write_png(root / "image_2" / name, left)
        write_png(root / "image_3" / name, right)
        (root / "disp_occ_0").mkdir(parents=True, exist_ok=True)
        (root / "disp_occ_0" / name).write_bytes(encode_png(kitti_codes(codes)))
    (root / "calib_cam_to_cam").mkdir()
    for seed in SEEDS:
        text = f"P_rect_02: {P_02}\nP_rect_03: {P_03}\n"
        (root / "calib_cam_to_cam" / f"{seed:06d}.txt").write_text(text)
    return root


@pytest.fixture
def middlebury(tmp_path):
    root = tmp_path / "middlebury"
    for seed in SEEDS:
        scene = root / f"Scene{seed}-perfect"
        left, right, codes = frame(seed)
        write_png(scene / "im0.png", left)
        write_png(scene / "im1.png", right)
        (scene / "disp0.pfm").write_bytes(pfm_bytes(float_map(codes, np.inf), little=seed == 0))
        (scene / "calib.txt").write_text(MIDDLEBURY_CALIB)
    return root


def cityscapes_fill(cityscapes, tmp_path) -> list[np.ndarray]:
    """The default fill of the Cityscapes tree: each frame's filled codes."""
    fill_tree(cityscapes, tmp_path / "reference")
    return [
        read_disparity(frame_path(tmp_path / "reference", "disparity", Frame("test", "city", 0, s)))
        for s in SEEDS
    ]


def test_kitti_tree_in_gives_kitti_tree_out_with_the_same_fill(cityscapes, kitti, tmp_path):
    reference = cityscapes_fill(cityscapes, tmp_path)
    report = fill_tree(kitti, tmp_path / "out")
    assert report.method == "stereo_background"
    assert (tmp_path / "out" / MARKER).is_file()
    for seed, name in zip(SEEDS, KITTI_NAMES, strict=True):
        stored = read_png(kitti / "disp_occ_0" / name)
        out = read_png(tmp_path / "out" / "disp_occ_0" / name)
        assert out.dtype == np.uint16 and (out > 0).all()
        measured = stored > 0
        np.testing.assert_array_equal(out[measured], stored[measured])  # bit-exact
        # the holes: the very codes of the Cityscapes fill, one code apart by encoding
        np.testing.assert_array_equal(out[~measured], reference[seed][~measured] - 1)


def test_middlebury_scenes_in_give_scenes_out_with_the_same_fill(cityscapes, middlebury, tmp_path):
    reference = cityscapes_fill(cityscapes, tmp_path)
    fill_tree(middlebury, tmp_path / "out")
    for seed in SEEDS:
        stored = read_pfm(middlebury / f"Scene{seed}-perfect" / "disp0.pfm")
        out = read_pfm(tmp_path / "out" / f"Scene{seed}-perfect" / "disp0.pfm")
        assert out.dtype == stored.dtype  # the byte order is the input's
        measured = np.isfinite(stored)
        assert out[measured].tobytes() == stored[measured].tobytes()
        np.testing.assert_array_equal(
            out[~measured], decode_disparity(reference[seed])[0][~measured]
        )
    # one scene folder is a scene out
    fill_tree(middlebury / "Scene0-perfect", tmp_path / "one")
    assert (tmp_path / "one" / "disp0.pfm").is_file()


@pytest.mark.parametrize("name", ["kitti", "pfm", "npy"])
def test_single_files_keep_their_format_and_the_same_fill(cityscapes, tmp_path, name):
    left, right, codes = frame(0)
    views = tmp_path / "views"
    write_png(views / "left.png", left)
    write_png(views / "right.png", right)
    write_png(views / "map.png", codes)
    run_views = ["--rgb", views / "left.png", "--right", views / "right.png"]
    assert run_cli(["fill", views / "map.png", tmp_path / "ref.png", *run_views]) == 0
    reference = decode_disparity(read_disparity(tmp_path / "ref.png"))[0]
    holes = codes == 0
    if name == "kitti":
        path, options = tmp_path / "map_kitti.png", ["--format", "kitti"]
        path.write_bytes(encode_png(kitti_codes(codes)))
    elif name == "pfm":
        path, options = tmp_path / "map.pfm", []
        path.write_bytes(pfm_bytes(float_map(codes, np.inf), little=False))
    else:
        path, options = tmp_path / "map.npy", []
        np.save(path, float_map(codes, np.nan).astype(np.float64))
    out = tmp_path / f"out{path.suffix}"
    assert run_cli(["fill", path, out, *run_views, *options]) == 0
    if name == "kitti":
        filled = read_png(out) / np.float32(256)
        stored = kitti_codes(codes)
        np.testing.assert_array_equal(read_png(out)[~holes], stored[~holes])
    elif name == "pfm":
        filled = read_pfm(out)
        assert filled.dtype.byteorder == ">"
        np.testing.assert_array_equal(filled[~holes], float_map(codes, np.inf)[~holes])
    else:
        filled = np.load(out)
        assert filled.dtype == np.float64
    np.testing.assert_array_equal(filled[holes], reference[holes])


def test_nothing_to_fill_round_trips_bit_exact(tmp_path):
    codes = tiny_frame_arrays(0)[1]
    dense = np.where(codes > 0, codes, 300).astype(np.uint16)
    (tmp_path / "in.pfm").write_bytes(pfm_bytes(float_map(dense, np.inf)))
    np.save(tmp_path / "in.npy", float_map(dense, np.nan))
    (tmp_path / "in_kitti.png").write_bytes(encode_png(kitti_codes(dense)))
    for source, options in (
        ("in.pfm", []),
        ("in.npy", []),
        ("in_kitti.png", ["--format", "kitti"]),
    ):
        out = tmp_path / f"out_{source}"
        assert run_cli(["fill", tmp_path / source, out, "--method", "nearest", *options]) == 0
        if source.endswith(".png"):
            np.testing.assert_array_equal(read_png(out), read_png(tmp_path / source))
        else:
            assert out.read_bytes() == (tmp_path / source).read_bytes()


def test_depth_from_each_frames_calibration(cityscapes, kitti, middlebury, tmp_path):
    fill_tree(kitti, tmp_path / "k", depth=tmp_path / "kd")
    out = read_png(tmp_path / "k" / "disp_occ_0" / KITTI_NAMES[0]) / 256.0
    depth = np.load(tmp_path / "kd" / "depth" / "000000_10.npy")
    assert depth.dtype == np.float32
    np.testing.assert_allclose(depth, BASELINE * FOCAL / out, rtol=1e-5)
    fill_tree(middlebury, tmp_path / "m", depth=tmp_path / "md", depth_format="png")
    filled = read_pfm(tmp_path / "m" / "Scene0-perfect" / "disp0.pfm").astype(np.float64)
    millimetres = read_png(tmp_path / "md" / "Scene0-perfect" / "depth0.png")
    expected = np.rint(1000 * BASELINE * FOCAL / (filled + DOFFS))
    np.testing.assert_array_equal(millimetres, np.where(expected <= 65535, expected, 0))
    fill_tree(cityscapes, tmp_path / "c", depth=tmp_path / "cd")
    stem = Frame("test", "city", 0, 0)
    filled = decode_disparity(read_disparity(frame_path(tmp_path / "c", "disparity", stem)))[0]
    depth = np.load(tmp_path / "cd" / "depth" / "test" / "city" / "city_000000_000000_depth.npy")
    np.testing.assert_allclose(depth, TINY_CAMERA.baseline * TINY_CAMERA.fx / filled, rtol=1e-5)
    # one map: its calibration given
    scene = middlebury / "Scene0-perfect"
    run = ["fill", scene / "disp0.pfm", tmp_path / "f.pfm", "--method", "nearest"]
    assert run_cli([*run, "--depth", tmp_path / "f.npy", "--calibration", scene / "calib.txt"]) == 0
    assert np.load(tmp_path / "f.npy").min() > 0


def test_a_frame_without_calibration_is_refused_by_name(kitti, middlebury, tmp_path, capsys):
    (kitti / "calib_cam_to_cam" / "000001.txt").unlink()
    with pytest.raises(DepthloopError, match=r"000001_10\.png: --depth: this frame has no calib"):
        fill_tree(kitti, tmp_path / "out", depth=tmp_path / "depth")
    assert not (tmp_path / "out").exists() and not (tmp_path / "depth").exists()
    (middlebury / "Scene1-perfect" / "calib.txt").write_text("cam0=[1 0 0; 0 1 0; 0 0 1]\n")
    with pytest.raises(DepthloopError, match=r"Scene1-perfect/calib\.txt: .*lacks baseline"):
        fill_tree(middlebury, tmp_path / "out", depth=tmp_path / "depth")
    path = middlebury / "Scene0-perfect" / "disp0.pfm"
    assert run_cli(["fill", path, tmp_path / "o.pfm", "--depth", tmp_path / "d.npy"]) == 2
    assert "one map's depth needs its rig; pass --calibration" in capsys.readouterr().err
    assert not (tmp_path / "o.pfm").exists()


def test_d_plus_doffs_not_positive_is_refused_with_nothing_written(middlebury, tmp_path):
    for seed in SEEDS:
        calib = middlebury / f"Scene{seed}-perfect" / "calib.txt"
        calib.write_text(MIDDLEBURY_CALIB.replace(f"doffs={DOFFS}", "doffs=-100"))
    with pytest.raises(DepthloopError, match=r"calib\.txt: d \+ doffs <= 0"):
        fill_tree(middlebury, tmp_path / "out", depth=tmp_path / "depth")
    assert not (tmp_path / "out").exists() and not (tmp_path / "depth").exists()


@pytest.mark.parametrize(
    ("break_it", "message"),
    [
        (
            lambda root: (root / "Scene1-perfect" / "disp0.pfm").write_bytes(b"Pf\n4 4\n-1\n"),
            r"Scene1-perfect/disp0\.pfm: PFM header says 4x4",
        ),
        (
            lambda root: (root / "Scene0-perfect" / "disp0.pfm").write_bytes(b"P6\n4 4\n255\n"),
            r"broken PFM header",
        ),
        (
            lambda root: write_png(
                root / "Scene1-perfect" / "im1.png", np.zeros((8, 8, 3), np.uint8)
            ),
            r"does not match its RGB image .*im1\.png",
        ),
    ],
)
def test_malformed_middlebury_is_refused_cleanly(middlebury, tmp_path, capsys, break_it, message):
    break_it(middlebury)
    assert run_cli(["fill", middlebury, tmp_path / "out"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and re.search(message, err), err
    assert not (tmp_path / "out").exists()


def test_malformed_kitti_is_refused_cleanly(kitti, tmp_path, capsys):
    assert run_cli(["fill", kitti.parent, tmp_path / "out"]) == 2
    assert "the folders holding image_2/: give " in capsys.readouterr().err
    write_png(kitti / "disp_occ_0" / KITTI_NAMES[1], np.zeros((32, 48, 3), np.uint8))
    assert run_cli(["fill", kitti, tmp_path / "out"]) == 2
    err = capsys.readouterr().err
    assert "000001_10.png: a KITTI disparity map has one channel, this PNG has 3" in err
    assert not (tmp_path / "out").exists()
    (kitti / "disp_noc_0").mkdir()
    assert run_cli(["fill", kitti, tmp_path / "out", "--maps", "disp_noc_0"]) == 2
    assert "disp_noc_0: holds no .png maps" in capsys.readouterr().err


def test_a_file_whose_format_cannot_be_told_is_refused(tmp_path, capsys):
    codes = tiny_frame_arrays(0)[1]
    (tmp_path / "map.bin").write_bytes(pfm_bytes(float_map(codes, np.inf)))
    assert run_cli(["fill", tmp_path / "map.bin", tmp_path / "out.pfm"]) == 2
    assert "cannot be told, but it starts like a PFM file; give --format pfm" in (
        capsys.readouterr().err
    )
    assert (
        run_cli(
            [
                "fill",
                tmp_path / "map.bin",
                tmp_path / "out.pfm",
                "--format",
                "pfm",
                "--method",
                "nearest",
            ]
        )
        == 0
    )


def test_confidence_goes_with_the_maps_format(kitti, middlebury, tmp_path):
    table = tiny_confidence_table(tmp_path / "table.json", expected_px=1.0)
    fill_tree(kitti, tmp_path / "k", confidence=tmp_path / "kc", confidence_table=table)
    codes = read_png(tmp_path / "kc" / "disp_occ_0" / KITTI_NAMES[0])
    measured = read_png(kitti / "disp_occ_0" / KITTI_NAMES[0]) > 0
    assert codes.dtype == np.uint16 and (codes[measured] == 65535).all()
    assert (codes[~measured] < 65535).all()
    fill_tree(middlebury, tmp_path / "m", confidence=tmp_path / "mc", confidence_table=table)
    confidence = read_pfm(tmp_path / "mc" / "Scene0-perfect" / "disp0.pfm")
    measured = np.isfinite(read_pfm(middlebury / "Scene0-perfect" / "disp0.pfm"))
    assert (confidence[measured] == 1).all() and (confidence[~measured] < 1).all()


def test_overwrite_replaces_only_a_map_depthloop_could_have_written(tmp_path, capsys):
    codes = tiny_frame_arrays(0)[1]
    np.save(tmp_path / "in.npy", float_map(codes, np.nan))
    np.save(tmp_path / "notes.npy", np.arange(5))
    run = ["fill", tmp_path / "in.npy", tmp_path / "notes.npy", "--method", "nearest"]
    assert run_cli([*run, "--overwrite"]) == 2
    assert "is not a 2-D float .npy array" in capsys.readouterr().err
    np.testing.assert_array_equal(np.load(tmp_path / "notes.npy"), np.arange(5))
    assert run_cli(["fill", tmp_path / "in.npy", tmp_path / "out.npy", "--method", "nearest"]) == 0
    assert run_cli([*run[:2], tmp_path / "out.npy", *run[3:], "--overwrite"]) == 0


def test_the_default_fills_hole_error_on_a_real_frame_is_the_same_in_every_format(tmp_path):
    """The real Middlebury pair, measured by the project's SGBM (as real_frames writes it),
    filled as a Cityscapes tree, a KITTI tree and a Middlebury scene: the same hole MAE."""
    from depthloop.pipeline.real_frames import write_real_tree

    real = tmp_path / "real"
    write_real_tree(real, ["motorcycle"], 5)
    stem = Frame("test", "middlebury", 0, 19)
    codes = read_disparity(frame_path(real, "disparity", stem))
    truth, known = decode_disparity(read_disparity(frame_path(real, "disparity_gt", stem)))
    left, right = (frame_path(real, kind, stem) for kind in ("leftImg8bit", "rightImg8bit"))
    kitti, scene = tmp_path / "kitti", tmp_path / "scene"
    (kitti / "disp_occ_0").mkdir(parents=True)
    (kitti / "disp_occ_0" / "000000_10.png").write_bytes(encode_png(kitti_codes(codes)))
    scene.mkdir()
    (scene / "disp0.pfm").write_bytes(pfm_bytes(float_map(codes, np.inf)))
    for folder, names in ((kitti, ("image_2/000000_10.png", "image_3/000000_10.png")),
                          (scene, ("im0.png", "im1.png"))):  # fmt: skip
        for view, name in zip((left, right), names, strict=True):
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(view.read_bytes())
    fill_tree(real, tmp_path / "out_cityscapes", splits=["test"])
    fill_tree(kitti, tmp_path / "out_kitti")
    fill_tree(scene, tmp_path / "out_scene")
    filled = {
        "cityscapes": decode_disparity(
            read_disparity(frame_path(tmp_path / "out_cityscapes", "disparity", stem))
        )[0].astype(np.float64),
        "kitti": read_png(tmp_path / "out_kitti" / "disp_occ_0" / "000000_10.png") / 256.0,
        "pfm": read_pfm(tmp_path / "out_scene" / "disp0.pfm").astype(np.float64),
    }
    holes = (codes == 0) & known
    errors = {
        name: float(np.abs(map_[holes] - truth[holes]).mean()) for name, map_ in filled.items()
    }
    assert holes.sum() > 1000
    assert errors["kitti"] == errors["cityscapes"] == errors["pfm"], errors
    np.testing.assert_array_equal(filled["kitti"], filled["cityscapes"])
    np.testing.assert_array_equal(filled["pfm"], filled["cityscapes"])
