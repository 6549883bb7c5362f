"""Middlebury stereo 2014 / 2021 (and ETH3D's two-view) scene folders: layout and calibration.

A scene folder holds::

    im0.png      left view (8-bit RGB)
    im1.png      right view
    disp0.pfm    left disparity, PFM float32 with inf where there is none (depthloop.io.pfm)
    calib.txt    the rig, one ``key=value`` per line

``calib.txt`` (Middlebury's 2014 page, "calibration files"): ``cam0=[f 0 cx; 0 f cy; 0 0 1]``
(the left camera matrix, f in px), ``cam1`` likewise, ``doffs`` the x-difference of the
principal points (px), ``baseline`` in **millimetres**, plus ``width``, ``height``, ``ndisp``,
and more that depthloop does not need. Depth is ``Z = baseline * f / (d + doffs)``: in mm with
the baseline as stated, in metres with it divided by 1000.

A folder of scenes (the 2014 set unpacked: ``Adirondack-perfect/``, ``Motorcycle-perfect/``...)
holds one such folder per scene.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from depthloop.errors import file_error
from depthloop.io.calibration import StereoCalibration, check_positive
from depthloop.io.cityscapes import is_hidden

LEFT_VIEW, RIGHT_VIEW = "im0.png", "im1.png"
MAP_FILE = "disp0.pfm"  # the left view's disparity; the 2014 set's ground truth
CALIBRATION_FILE = "calib.txt"
CALIBRATION_KEYS = ("cam0", "baseline", "doffs")  # what depth needs
MILLIMETRES_PER_METRE = 1000.0
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def read_middlebury_calibration(path: str | Path) -> StereoCalibration:
    """Read a Middlebury ``calib.txt``.

    Args:
        path: the file.

    Returns:
        The rig: ``f = cam0[0, 0]`` px, ``baseline / 1000`` m, ``doffs`` px.

    Raises:
        DepthloopError: the file is missing, lacks ``cam0``, ``baseline`` or ``doffs``, or they
            are not numbers (``f`` and the baseline > 0); the message names the file.
    """
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except FileNotFoundError:
        raise file_error(path, "missing; every Middlebury scene has its calib.txt") from None
    except IsADirectoryError:
        raise file_error(path, "is a folder; give the scene's calib.txt") from None
    entries = {}
    for line in text.splitlines():
        key, equals, value = line.partition("=")
        if equals:
            entries[key.strip()] = value.strip()
    missing = [key for key in CALIBRATION_KEYS if key not in entries]
    if missing:
        raise file_error(
            path,
            f"Middlebury calib.txt lacks {', '.join(missing)} (depth needs cam0=[f 0 cx; ...], "
            "baseline= in mm and doffs= in px); restore the scene's own calib.txt",
        )
    camera = re.findall(NUMBER, entries["cam0"])
    try:
        focal = float(camera[0])
        baseline = float(entries["baseline"]) / MILLIMETRES_PER_METRE
        doffs = float(entries["doffs"])
    except (IndexError, ValueError):
        raise file_error(
            path, "cam0, baseline and doffs must be numbers (cam0=[f 0 cx; 0 f cy; 0 0 1])"
        ) from None
    check_positive(path, {"cam0's f": focal, "baseline": baseline})
    if doffs != doffs or abs(doffs) == float("inf"):
        raise file_error(path, f"doffs must be a finite number, found {doffs!r}; fix it")
    return StereoCalibration(focal, baseline, doffs, path)


def is_scene(folder: Path) -> bool:
    """Whether ``folder`` is a Middlebury scene folder: it holds ``im0.png``."""
    return (folder / LEFT_VIEW).is_file()


def is_middlebury(root: Path) -> bool:
    """Whether ``root`` is one Middlebury scene or a folder of them."""
    return is_scene(root) or any(
        is_scene(child) for child in root.iterdir() if child.is_dir() and not is_hidden(child)
    )


@dataclass(frozen=True)
class Scene:
    """One Middlebury scene: where its files are (``relative``: the scene's folder below the
    root, ``.`` for a root that is a scene)."""

    relative: Path
    disparity: Path | None
    left: Path
    right: Path
    calibration: Path


def discover_scenes(root: str | Path, map_file: str | None = None) -> list[Scene]:
    """The scenes of a Middlebury root: itself where it is one, else each scene folder in it.

    Args:
        root: a scene folder, or a folder of scene folders.
        map_file: the disparity file's name in each scene (default ``disp0.pfm``); None maps are
            listed where ``map_file`` is ``""`` (a tree of pairs to measure).

    Returns:
        One ``Scene`` per folder, sorted by name.

    Raises:
        DepthloopError: no scene, or a scene without its map.
    """
    root = Path(root)
    name = MAP_FILE if map_file is None else map_file
    if is_scene(root):
        folders = [root]
    else:
        folders = sorted(
            child
            for child in root.iterdir()
            if child.is_dir() and not is_hidden(child.relative_to(root)) and is_scene(child)
        )
    if not folders:
        raise file_error(root, f"not a Middlebury scene (no {LEFT_VIEW}) nor a folder of scenes")
    scenes = []
    for folder in folders:
        disparity = folder / name if name else None
        if disparity is not None and not disparity.is_file():
            raise file_error(
                disparity,
                f"missing; scene {folder.name} has {LEFT_VIEW} but no {name} (restore it, remove "
                "the scene, or name the map file with --maps)",
            )
        scenes.append(
            Scene(
                folder.relative_to(root),
                disparity,
                folder / LEFT_VIEW,
                folder / RIGHT_VIEW,
                folder / CALIBRATION_FILE,
            )
        )
    return scenes
