"""Middlebury scene folders and calib.txt, and the bad-input errors."""

from __future__ import annotations

import pytest

from depthloop.errors import DepthloopError
from depthloop.io.middlebury import discover_scenes, read_middlebury_calibration

# Middlebury 2014's Motorcycle-perfect/calib.txt
CALIB = """cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]
cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]
doffs=124.343
baseline=193.001
width=2964
height=1988
ndisp=270
isint=0
vmin=23
vmax=245
dyavg=0
dymax=0
"""


def test_calibration(tmp_path):
    (tmp_path / "calib.txt").write_text(CALIB)
    rig = read_middlebury_calibration(tmp_path / "calib.txt")
    assert rig.focal_px == pytest.approx(3979.911)
    assert rig.baseline_m == pytest.approx(0.193001)  # stated in mm
    assert rig.doffs_px == pytest.approx(124.343)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (CALIB.replace("doffs=124.343\n", ""), r"lacks doffs"),
        ("width=3\n", r"lacks cam0, baseline, doffs"),
        (CALIB.replace("baseline=193.001", "baseline=wide"), r"must be numbers"),
        (CALIB.replace("baseline=193.001", "baseline=0"), r"baseline must be a finite number > 0"),
    ],
)
def test_bad_calibration_is_refused(tmp_path, text, message):
    (tmp_path / "calib.txt").write_text(text)
    with pytest.raises(DepthloopError, match=rf"calib\.txt: .*{message}"):
        read_middlebury_calibration(tmp_path / "calib.txt")


def scene(folder, map_file: bool = True):
    folder.mkdir(parents=True)
    for name in ("im0.png", "im1.png", "calib.txt") + ("disp0.pfm",) * map_file:
        (folder / name).write_bytes(b"")


def test_one_scene_or_a_folder_of_scenes(tmp_path):
    scene(tmp_path / "Motorcycle")
    scene(tmp_path / "Adirondack")
    (tmp_path / "notes").mkdir()
    (one,) = discover_scenes(tmp_path / "Motorcycle")
    assert str(one.relative) == "." and one.disparity == tmp_path / "Motorcycle" / "disp0.pfm"
    scenes = discover_scenes(tmp_path)
    assert [str(s.relative) for s in scenes] == ["Adirondack", "Motorcycle"]
    scene(tmp_path / "Bicycle", map_file=False)
    with pytest.raises(DepthloopError, match=r"Bicycle/disp0\.pfm: missing; scene Bicycle"):
        discover_scenes(tmp_path)
    assert len(discover_scenes(tmp_path, map_file="")) == 3  # pairs to measure need no map
    with pytest.raises(DepthloopError, match=r"not a Middlebury scene"):
        discover_scenes(tmp_path / "notes")
