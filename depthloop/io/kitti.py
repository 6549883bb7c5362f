"""KITTI stereo 2012 / 2015 (and DrivingStereo): disparity encoding, calibration and layout.

The encoding (KITTI's devkit, ``disp_read.m`` / ``io_disp.h``): a single-channel **uint16** PNG,
``p = 0`` a pixel without disparity, else ``d = p / 256`` pixels (Cityscapes stores
``256 d + 1``: the same step, one code apart).

The layout of a tree (one split of KITTI, e.g. ``training/``)::

    image_2/000000_10.png        left colour view (8-bit RGB)
    image_3/000000_10.png        right colour view (KITTI 2012: colored_0/ and colored_1/)
    disp_occ_0/000000_10.png     disparity maps (or disp_noc_0/, or a folder of the user's)
    calib_cam_to_cam/000000.txt  per-frame calibration (KITTI 2015; or calib/000000.txt, KITTI
                                 2012's; or one calib_cam_to_cam.txt beside the folders)

The calibration: rows ``P_rect_02: ...`` and ``P_rect_03: ...`` (``P2:`` / ``P3:`` in KITTI 2012's
per-frame files), each a 3x4 projection matrix row by row; ``f = P[0, 0]`` and the baseline
``B = (P_02[0, 3] - P_03[0, 3]) / f`` metres, the two colour cameras' distance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthloop.errors import DepthloopError, file_error
from depthloop.io.calibration import StereoCalibration, check_positive
from depthloop.io.cityscapes import MAX_CODE, is_hidden, read_png

KITTI_SCALE = 256.0  # KITTI stores 256 * d in a uint16
LEFT_VIEWS, RIGHT_VIEWS = "image_2", "image_3"
# KITTI 2012's colour views (its image_0/ and image_1/ are grey): the same cameras 2 and 3
VIEW_FOLDERS = ((LEFT_VIEWS, RIGHT_VIEWS), ("colored_0", "colored_1"))
# the maps folders of KITTI's own trees, in the order one is taken when the tree holds several
# (the all-pixel maps first: the denser ground truth of the two)
MAPS_FOLDERS = ("disp_occ_0", "disp_noc_0", "disp_occ", "disp_noc")
PER_FRAME_CALIBRATION = ("calib_cam_to_cam", "calib")  # KITTI 2015's folder, KITTI 2012's
SHARED_CALIBRATION = "calib_cam_to_cam.txt"  # the raw data's one file for a whole drive
PROJECTIONS = (("P_rect_02", "P_rect_03"), ("P2", "P3"))  # left and right colour cameras
PROJECTION_VALUES = 12  # 3x4, row by row


def decode_kitti(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """KITTI uint16 codes (H, W) -> (disparity float32 px with 0 at holes, valid bool)."""
    valid = codes > 0
    disparity = codes.astype(np.float32)
    disparity /= np.float32(KITTI_SCALE)  # exact: a power of two
    return disparity, valid


def encode_kitti(disparity: np.ndarray, like: np.ndarray | None = None) -> np.ndarray:
    """Disparity in px (float, (H, W)) -> KITTI uint16 codes ``round(256 d)``, clipped to
    ``[1, 65535]``: every pixel given holds a value (a filled hole never reads back as one)."""
    codes = np.rint(np.asarray(disparity, np.float64) * KITTI_SCALE)
    return np.clip(codes, 1, MAX_CODE).astype(np.uint16)


def kitti_to_cityscapes(codes: np.ndarray) -> np.ndarray:
    """KITTI codes (H, W) -> Cityscapes codes: ``p + 1`` where measured (the same 1/256 px
    step), 0 at holes; the top KITTI code, 65535, stays 65535 (1/256 px less, for the fills)."""
    return np.where(codes > 0, np.minimum(codes, MAX_CODE - 1) + 1, 0).astype(np.uint16)


def cityscapes_to_kitti(codes: np.ndarray) -> np.ndarray:
    """Cityscapes codes (H, W) with a value -> KITTI codes ``p - 1``, at least 1 (a value)."""
    return (np.maximum(codes, 2) - 1).astype(np.uint16)


def read_kitti_disparity(path: str | Path) -> np.ndarray:
    """Read a KITTI disparity PNG as KITTI's uint16 codes.

    KITTI stores ``p = 256 d`` (its devkit's ``disp_read.m``), Cityscapes ``256 d + 1``: the same
    1/256 px step, one code apart; ``read_map(path, "kitti").codes()`` gives the Cityscapes
    codes the fills read.

    Args:
        path: the PNG file: single-channel uint16 (KITTI's ``disp_occ_0/`` or ``disp_noc_0/``).

    Returns:
        uint16 codes (H, W): 0 a hole, else ``d = p / 256`` px.

    Raises:
        DepthloopError: the file is missing, not a PNG, damaged, 8-bit, or has several channels
            (a coloured picture of a map); the message names the file and the fix.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> codes = np.array([[0, 256, 640]], np.uint16)  # a hole, 1 px and 2.5 px
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/000000_10.png", codes)
        ...     read = depthloop.read_kitti_disparity(f"{tmp}/000000_10.png")
        >>> read.dtype, read.tolist()
        (dtype('uint16'), [[0, 256, 640]])
    """
    path = Path(path)
    image = read_png(path)
    if image.ndim == 3:
        raise file_error(
            path,
            f"a KITTI disparity map has one channel, this PNG has {image.shape[2]} (a coloured "
            "picture of a map?); give the uint16 map (KITTI's disp_occ_0/ or disp_noc_0/, "
            "p = 256 d)",
        )
    if image.dtype != np.uint16:
        raise file_error(
            path,
            f"a KITTI disparity map is a 16-bit PNG (p = 256 d), this one is {image.dtype} "
            "(8-bit depth holds no sub-pixel disparity); save the map as uint16 codes",
        )
    return image


def frame_id(name: str) -> str:
    """The scene number a KITTI file name starts with: ``000000_10.png`` -> ``000000``."""
    return Path(name).stem.split("_")[0]


def _numbers(path: Path) -> dict[str, list[float]]:
    """The ``KEY: v v v`` rows of a KITTI calibration file holding numbers."""
    try:
        text = path.read_text(errors="replace")
    except FileNotFoundError:
        raise file_error(path, "missing; check the path, or restore the file") from None
    except IsADirectoryError:
        raise file_error(path, "is a folder; give the calibration file") from None
    rows = {}
    for line in text.splitlines():
        key, colon, values = line.partition(":")
        if not colon:
            continue
        try:
            rows[key.strip()] = [float(value) for value in values.split()]
        except ValueError:
            continue  # calib_time: 09-Jan-2012 13:57:47 and such
    return rows


def read_kitti_calibration(path: str | Path) -> StereoCalibration:
    """Read a KITTI calibration file (``calib_cam_to_cam.txt`` or a per-frame one).

    Args:
        path: the text file with ``P_rect_02`` / ``P_rect_03`` (or ``P2`` / ``P3``) rows.

    Returns:
        The colour pair's rig: ``f = P_02[0, 0]`` px, ``B = (P_02[0, 3] - P_03[0, 3]) / f`` m,
        no doffs (rectified views share the principal point).

    Raises:
        DepthloopError: the file is missing, lacks both rows, a row has not 12 numbers, or
            ``f`` or ``B`` is not > 0; the message names the file.
    """
    path = Path(path)
    rows = _numbers(path)
    for left_key, right_key in PROJECTIONS:
        if left_key in rows and right_key in rows:
            break
    else:
        raise file_error(
            path,
            "KITTI calibration lacks the colour cameras' projections (P_rect_02 and P_rect_03, "
            "or P2 and P3); give KITTI's calib_cam_to_cam.txt or the frame's calib file",
        )
    matrices = []
    for key in (left_key, right_key):
        if len(rows[key]) != PROJECTION_VALUES:
            raise file_error(
                path, f"{key} holds {len(rows[key])} numbers, not the 12 of a 3x4 matrix; fix it"
            )
        matrices.append(np.array(rows[key]).reshape(3, 4))
    left, right = matrices
    focal = float(left[0, 0])
    baseline = float(left[0, 3] - right[0, 3]) / focal if focal else float("nan")
    check_positive(path, {f"{left_key}[0, 0] (f)": focal, "the baseline": baseline})
    return StereoCalibration(focal, baseline, 0.0, path)


def calibration_path(root: Path, name: str) -> Path | None:
    """The calibration file of frame ``name`` of the tree at ``root``: its per-frame file, or
    the tree's (or its parent's) ``calib_cam_to_cam.txt``; None where there is none."""
    scene = frame_id(name)
    candidates = [root / folder / f"{scene}.txt" for folder in PER_FRAME_CALIBRATION]
    candidates += [root / SHARED_CALIBRATION, root.parent / SHARED_CALIBRATION]
    return next((path for path in candidates if path.is_file()), None)


def view_folders(root: Path) -> tuple[Path, Path]:
    """The left and right colour views' folders of a KITTI tree: ``image_2/`` and
    ``image_3/`` (KITTI 2015), or ``colored_0/`` and ``colored_1/`` (KITTI 2012)."""
    for left, right in VIEW_FOLDERS:
        if (root / left).is_dir():
            return root / left, root / right
    return root / LEFT_VIEWS, root / RIGHT_VIEWS


def is_kitti_tree(root: Path) -> bool:
    """Whether ``root`` is a KITTI tree: it holds ``image_2/`` (or KITTI 2012's
    ``colored_0/``)."""
    return view_folders(root)[0].is_dir()


def maps_folder(root: Path, maps: str | None) -> Path:
    """The folder of a KITTI tree's disparity maps: ``maps`` (a folder name inside the tree)
    or the first of ``MAPS_FOLDERS`` the tree holds.

    Raises:
        DepthloopError: ``maps`` is not a folder of the tree, or the tree holds none of
            ``MAPS_FOLDERS``.
    """
    if maps is not None:
        if Path(maps).name != maps or maps in (".", ".."):
            raise file_error(root, f"--maps {maps!r} is not a folder name inside the tree")
        if not (root / maps).is_dir():
            raise file_error(root / maps, "missing; --maps names a folder of the KITTI tree")
        return root / maps
    found = [root / name for name in MAPS_FOLDERS if (root / name).is_dir()]
    if not found:
        raise file_error(
            root,
            f"KITTI tree without disparity maps (none of {', '.join(MAPS_FOLDERS)}/); give the "
            "folder of your maps with --maps NAME",
        )
    return found[0]


@dataclass(frozen=True)
class KittiFrame:
    """One frame of a KITTI tree: its map, views and calibration (None where absent)."""

    name: str  # the file name, e.g. 000000_10.png
    disparity: Path | None
    left: Path
    right: Path
    calibration: Path | None


def discover_kitti(
    root: str | Path, maps: str | None = None, disparity: bool = True
) -> list[KittiFrame]:
    """The frames of a KITTI tree, by its maps (``disparity``) or else by its left views.

    Args:
        root: the folder holding ``image_2/`` (and ``image_3/``, the maps folder).
        maps: the maps folder's name (``maps_folder``).
        disparity: list the frames of the maps folder; otherwise those of ``image_2/``.

    Returns:
        One ``KittiFrame`` per PNG, sorted by name; a view's path is where it would be, whether
        or not the file is there (the reader names a missing one).

    Raises:
        DepthloopError: no such tree, no maps folder, or no frame in it.
    """
    root = Path(root)
    if not is_kitti_tree(root):
        raise file_error(root, f"not a KITTI tree (no {LEFT_VIEWS}/ folder)")
    left_views, right_views = view_folders(root)
    folder = maps_folder(root, maps) if disparity else left_views
    names = sorted(
        path.name
        for path in folder.glob("*.png")
        if path.is_file() and not is_hidden(path.relative_to(folder))
    )
    if not names:
        raise file_error(folder, "holds no .png maps; give the folder of the tree's maps")
    return [
        KittiFrame(
            name,
            folder / name if disparity else None,
            left_views / name,
            right_views / name,
            calibration_path(root, name),
        )
        for name in names
    ]


def check_kitti_views(frames: list[KittiFrame], right: bool) -> None:
    """Refuse a frame whose left view (and right view, with ``right``) is missing."""
    for frame in frames:
        for path in (frame.left, frame.right) if right else (frame.left,):
            if not path.is_file():
                raise DepthloopError(
                    f"{path}: missing; frame {frame.name} has a map but no view here (restore "
                    "it, or remove the frame)"
                )
