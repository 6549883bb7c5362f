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

import numpy as np

from depthloop.errors import file_error
from depthloop.io.calibration import StereoCalibration, check_positive
from depthloop.io.cityscapes import Camera, is_hidden, read_rgb, write_png
from depthloop.io.pfm import decode_pfm, read_pfm, write_pfm

LEFT_VIEW, RIGHT_VIEW = "im0.png", "im1.png"
MAP_FILE = "disp0.pfm"  # the left view's disparity; the 2014 set's ground truth
CALIBRATION_FILE = "calib.txt"
CALIBRATION_KEYS = ("cam0", "baseline", "doffs")  # what depth needs
MILLIMETRES_PER_METRE = 1000.0
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _entries(path: Path) -> dict[str, str]:
    """The ``key=value`` rows of a ``calib.txt``."""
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
    return entries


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
    entries = _entries(path)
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


@dataclass(frozen=True)
class SceneData:
    """What a Middlebury scene folder holds, read: the views (uint8 RGB (H, W, 3)), the
    disparity (float32 px (H, W), 0 where ``valid`` is False: inf in the file) and the rig as
    a camera (``cam0``'s f and principal point, the baseline in metres; ``doffs`` beside)."""

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    valid: np.ndarray
    camera: Camera
    doffs_px: float


def calibration_text(camera: Camera, doffs_px: float, width: int, height: int, ndisp: int) -> str:
    """A Middlebury ``calib.txt`` for a rig: ``cam0`` and ``cam1`` (its principal point
    ``doffs`` to the right), ``doffs``, the baseline in mm, the size and the search range."""
    cam0 = f"[{camera.fx!r} 0 {camera.u0!r}; 0 {camera.fy!r} {camera.v0!r}; 0 0 1]"
    cam1 = f"[{camera.fx!r} 0 {camera.u0 + doffs_px!r}; 0 {camera.fy!r} {camera.v0!r}; 0 0 1]"
    rows = [
        f"cam0={cam0}",
        f"cam1={cam1}",
        f"doffs={doffs_px!r}",
        f"baseline={camera.baseline * MILLIMETRES_PER_METRE!r}",
        f"width={width}",
        f"height={height}",
        f"ndisp={ndisp}",
    ]
    return "\n".join(rows) + "\n"


def write_scene(
    folder: str | Path,
    left: np.ndarray,
    right: np.ndarray,
    disparity: np.ndarray,
    valid: np.ndarray,
    calibration: str,
) -> None:
    """Write a Middlebury scene folder: ``im0.png``, ``im1.png`` (uint8 RGB (H, W, 3)),
    ``disp0.pfm`` (``disparity`` float32 px (H, W), inf where not ``valid``) and ``calib.txt``
    (``calibration``, as ``calibration_text`` writes it)."""
    folder = Path(folder)
    write_png(folder / LEFT_VIEW, left)
    write_png(folder / RIGHT_VIEW, right)
    values = np.where(valid, disparity, np.inf).astype("<f4")
    write_pfm(folder / MAP_FILE, values)
    (folder / CALIBRATION_FILE).write_text(calibration)


def read_scene(folder: str | Path) -> SceneData:
    """Read a Middlebury scene folder (``write_scene``'s files, or the dataset's own).

    Raises:
        DepthloopError: a file is missing or malformed, or the views and the map differ in
            size; the message names the file.
    """
    folder = Path(folder)
    (scene,) = discover_scenes(folder)
    assert scene.disparity is not None, "a scene's map is listed by discover_scenes"
    left, right = read_rgb(scene.left), read_rgb(scene.right)
    disparity, valid = decode_pfm(read_pfm(scene.disparity))
    for path, view in ((scene.left, left), (scene.right, right)):
        if view.shape[:2] != disparity.shape:
            raise file_error(
                path,
                f"size {view.shape[1]}x{view.shape[0]} differs from {scene.disparity} "
                f"({disparity.shape[1]}x{disparity.shape[0]}); give the scene's own views",
            )
    rig = read_middlebury_calibration(scene.calibration)
    cam0 = [float(value) for value in re.findall(NUMBER, _entries(scene.calibration)["cam0"])]
    if len(cam0) != 9:
        raise file_error(scene.calibration, "cam0 must be a 3x3 matrix [f 0 cx; 0 f cy; 0 0 1]")
    camera = Camera(rig.baseline_m, cam0[0], cam0[4], cam0[2], cam0[5])
    return SceneData(left, right, disparity, valid, camera, rig.doffs_px)
