"""The disparity formats depthloop reads and writes, and how a file's format is told.

Each format (``FORMATS``) reads a map as stored, decodes it to disparity in px and a validity
mask, and encodes filled values back in its own encoding; docs/formats.md states each encoding
and where it comes from:

- ``cityscapes``: uint16 PNG ``p = 256 d + 1``, 0 a hole (``depthloop.io.cityscapes``);
- ``kitti``: uint16 PNG ``p = 256 d``, 0 a hole (``depthloop.io.kitti``);
- ``pfm``: float32 PFM, inf a hole (``depthloop.io.pfm``), Middlebury's maps;
- ``npy``: a float ``.npy``, 0 / NaN / inf a hole (``depthloop.io.plain``).

The fills work on Cityscapes codes (``MapFrame.codes``: the map at 1/256 px, the step of both
PNG encodings); the written map keeps every measured pixel exactly as read, in its own encoding,
and takes the filled values only at its holes (``MapFrame.filled``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthloop.errors import file_error
from depthloop.io.calibration import StereoCalibration, npy_bytes
from depthloop.io.cityscapes import (
    PNG_SIGNATURE,
    Camera,
    decode_disparity,
    encode_disparity,
    encode_png,
    read_disparity,
)
from depthloop.io.kitti import (
    cityscapes_to_kitti,
    decode_kitti,
    encode_kitti,
    kitti_to_cityscapes,
    read_kitti_calibration,
    read_kitti_disparity,
)
from depthloop.io.middlebury import read_middlebury_calibration
from depthloop.io.pfm import COLOUR_MAGIC, GREY_MAGIC, decode_pfm, encode_pfm, read_pfm
from depthloop.io.pfm import encode_pfm_values as encode_pfm_like
from depthloop.io.plain import NPY_MAGIC, decode_npy, encode_npy_values, read_npy

CITYSCAPES, KITTI, PFM, NPY = "cityscapes", "kitti", "pfm", "npy"
# a fill works with disparities below this: the Cityscapes codes end at (65535 - 1) / 256 px
# (a measurement above that is clipped to it, in what the fill reads only)
MAX_FILL_DISPARITY_PX = 256.0


def _cityscapes_values(disparity: np.ndarray, like: np.ndarray) -> np.ndarray:
    return encode_disparity(disparity)


def _identity(codes: np.ndarray) -> np.ndarray:
    return codes


def _png_measured(codes: np.ndarray) -> np.ndarray:
    return codes > 0


def _pfm_measured(values: np.ndarray) -> np.ndarray:
    return decode_pfm(values)[1]


def _npy_measured(values: np.ndarray) -> np.ndarray:
    return decode_npy(values)[1]


@dataclass(frozen=True)
class MapFormat:
    """One disparity encoding: ``read`` a file as stored, ``decode`` it (disparity float32 px,
    valid bool), ``encode`` disparity px as stored values of the dtype of a read map ``like``,
    ``to_bytes`` a stored map as the file's bytes; ``suffix`` of a single file; a map made
    here (a matcher's) is of ``dtype`` with ``hole`` where it has no value; ``measured``: the
    valid mask alone. The integer encodings convert to and from Cityscapes codes directly
    (``to_codes``, ``from_codes``: exact, without the float round trip)."""

    name: str
    suffix: str
    read: Callable[[Path], np.ndarray]
    decode: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    encode: Callable[[np.ndarray, np.ndarray], np.ndarray]
    to_bytes: Callable[[np.ndarray], bytes]
    dtype: str
    hole: float
    measured: Callable[[np.ndarray], np.ndarray]
    to_codes: Callable[[np.ndarray], np.ndarray] | None = None
    from_codes: Callable[[np.ndarray], np.ndarray] | None = None


FORMATS = {
    CITYSCAPES: MapFormat(
        CITYSCAPES,
        ".png",
        read_disparity,
        decode_disparity,
        _cityscapes_values,
        encode_png,
        "uint16",
        0,
        _png_measured,
        _identity,
        _identity,
    ),
    KITTI: MapFormat(
        KITTI,
        ".png",
        read_kitti_disparity,
        decode_kitti,
        encode_kitti,
        encode_png,
        "uint16",
        0,
        _png_measured,
        kitti_to_cityscapes,
        cityscapes_to_kitti,
    ),
    # Middlebury's own hole value; little-endian, as Middlebury's files are
    PFM: MapFormat(
        PFM,
        ".pfm",
        read_pfm,
        decode_pfm,
        encode_pfm_like,
        encode_pfm,
        "<f4",
        float("inf"),
        _pfm_measured,
    ),
    # NaN: no value a measurement could hold
    NPY: MapFormat(
        NPY,
        ".npy",
        read_npy,
        decode_npy,
        encode_npy_values,
        npy_bytes,
        "float32",
        float("nan"),
        _npy_measured,
    ),
}
FORMAT_NAMES = tuple(FORMATS)
BY_SUFFIX = {".pfm": PFM, ".npy": NPY, ".png": CITYSCAPES}  # a PNG is Cityscapes unless told


@dataclass(frozen=True)
class MapFrame:
    """A map as read (``stored``, in ``format``'s encoding) from ``path``."""

    format: str
    stored: np.ndarray
    path: Path

    @classmethod
    def from_codes(cls, format: str, codes: np.ndarray, path: Path) -> MapFrame:
        """A map made here (a matcher's, a fill's) from Cityscapes ``codes`` (H, W), in
        ``format``'s encoding with its hole value where the codes have none."""
        map_format = FORMATS[format]
        if map_format.from_codes is not None:
            stored = np.where(codes > 0, map_format.from_codes(codes), map_format.hole)
            return cls(format, stored.astype(map_format.dtype), path)
        like = np.empty(0, map_format.dtype)
        disparity, valid = decode_disparity(codes)
        values = map_format.encode(disparity, like)
        stored = np.where(valid, values, map_format.hole).astype(map_format.dtype)
        return cls(format, stored, path)

    def decoded(self) -> tuple[np.ndarray, np.ndarray]:
        """(disparity float32 px with 0 at holes, valid bool), both (H, W)."""
        return FORMATS[self.format].decode(self.stored)

    def codes(self) -> np.ndarray:
        """The map as Cityscapes uint16 codes, what the fills read (measurements at 1/256 px).

        Raises:
            DepthloopError: a measured disparity above ``MAX_FILL_DISPARITY_PX``, naming the
                file.
        """
        map_format = FORMATS[self.format]
        if map_format.to_codes is not None:
            return map_format.to_codes(self.stored)
        disparity, valid = self.decoded()
        largest = float(disparity[valid].max()) if valid.any() else 0.0
        if largest >= MAX_FILL_DISPARITY_PX:
            raise file_error(
                self.path,
                f"holds disparities up to {largest:g} px; the fills work up to "
                f"{MAX_FILL_DISPARITY_PX:g} px (uint16 at 1/256 px): give the map and its views "
                "at half the resolution (Middlebury's half-size H set, for one)",
            )
        return encode_disparity(disparity, valid)

    def filled(self, codes: np.ndarray) -> np.ndarray:
        """The stored map with its holes taken from filled Cityscapes ``codes`` (H, W): every
        measured pixel as read, bit for bit; a pixel the fill left a hole stays as read."""
        map_format = FORMATS[self.format]
        keep = map_format.measured(self.stored) | (codes == 0)
        if map_format.from_codes is not None:
            values = map_format.from_codes(codes)
        else:
            values = map_format.encode(decode_disparity(codes)[0], self.stored)
        # np.where gives the native byte order: the stored map's own is kept
        return np.where(keep, self.stored, values).astype(self.stored.dtype, copy=False)

    def disparity_of(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(disparity float32 px, has a value bool) of the filled map of ``codes``: measured
        pixels at their stored values, filled ones at the fill's."""
        return FORMATS[self.format].decode(self.filled(codes))


def read_map(path: str | Path, format: str) -> MapFrame:
    """Read a disparity map in ``format`` (``FORMATS``), as stored.

    Args:
        path: the file.
        format: one of ``FORMAT_NAMES``: ``cityscapes`` (uint16 PNG ``p = 256 d + 1``, 0 a
            hole), ``kitti`` (uint16 PNG ``p = 256 d``, 0 a hole), ``pfm`` (float32 PFM, inf
            a hole) or ``npy`` (a float ``.npy``, 0 / NaN / inf a hole); docs/formats.md.

    Returns:
        The ``MapFrame``: ``stored``, the map (H, W) as stored in the format's encoding, its
        ``format`` and ``path``; ``decoded()`` gives (disparity float32 px with 0 at holes,
        valid bool), ``codes()`` the uint16 Cityscapes codes (H, W) the fills read, and
        ``filled(codes)`` the stored map with only its holes taken from filled codes.

    Raises:
        DepthloopError: ``format`` is not one of ``FORMAT_NAMES``, or the file is missing or
            not a map of that format (the message names the file and the fix).

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_pfm(f"{tmp}/disp0.pfm", np.array([[2.5, np.inf]], np.float32))
        ...     frame = depthloop.read_map(f"{tmp}/disp0.pfm", "pfm")
        >>> frame.format, frame.stored.dtype.str, frame.stored.shape
        ('pfm', '<f4', (1, 2))
        >>> frame.codes()  # what the fills read: Cityscapes codes, 0 at the hole
        array([[641,   0]], dtype=uint16)
    """
    path = Path(path)
    if format not in FORMATS:
        raise file_error(path, f"no map format {format!r}; give one of {', '.join(FORMAT_NAMES)}")
    return MapFrame(format, FORMATS[format].read(path), path)


def sniffed(path: Path) -> str | None:
    """The format a file's first bytes say it is (a PNG: ``cityscapes``), or None."""
    try:
        with open(path, "rb") as file:
            head = file.read(8)
    except OSError:
        return None
    if head.startswith(PNG_SIGNATURE):
        return CITYSCAPES
    if head[:2] in (GREY_MAGIC, COLOUR_MAGIC) and head[2:3].isspace():
        return PFM
    if head.startswith(NPY_MAGIC):
        return NPY
    return None


def file_format(path: Path, format: str | None) -> str:
    """The format of a single map file: ``format`` where given, else told by its suffix
    (``.png`` Cityscapes, ``.pfm``, ``.npy``).

    Raises:
        DepthloopError: an unknown ``format``, or a suffix that tells none: the message says
            what the file's first bytes look like and which ``--format`` reads it.
    """
    if format is not None:
        if format not in FORMATS:
            raise file_error(path, f"--format {format}: give one of {', '.join(FORMAT_NAMES)}")
        return format
    by_suffix = BY_SUFFIX.get(path.suffix.lower())
    seen = sniffed(path) if path.is_file() else None
    if by_suffix is not None:
        if seen is not None and FORMATS[seen].suffix != FORMATS[by_suffix].suffix:
            raise file_error(
                path,
                f"is named {path.suffix} but its first bytes are a {seen.upper()} file's; "
                f"give --format {seen}, or rename it",
            )
        return by_suffix
    if seen is None:
        what = "and its first bytes are none of PNG, PFM or .npy"
        fix = f"convert it to one of them, or give --format ({', '.join(FORMAT_NAMES)})"
    elif seen == CITYSCAPES:
        what = "but it starts like a PNG"
        fix = "give --format cityscapes (256 d + 1) or kitti (256 d)"
    else:
        what, fix = f"but it starts like a {seen.upper()} file", f"give --format {seen}"
    raise file_error(
        path,
        f"the format of a map named {path.suffix or 'without a suffix'} cannot be told, {what}; "
        f"{fix}",
    )


def read_calibration(path: str | Path) -> StereoCalibration:
    """Read a frame's calibration, whichever layout's it is.

    A ``.json`` file is a Cityscapes ``*_camera.json``; a file with a ``cam0=`` row is a
    Middlebury ``calib.txt`` (``key=value`` rows: ``cam0``, ``baseline`` in mm, ``doffs``);
    any other is a KITTI calibration file (``KEY: values`` rows with ``P_rect_02`` /
    ``P_rect_03``, or ``P2`` / ``P3``).

    Args:
        path: the file.

    Returns:
        The rig, a ``StereoCalibration``: ``focal_px`` (px), ``baseline_m`` (m), ``doffs_px``
        (px, Middlebury's; 0 for the others) and ``source`` (the file, named in errors);
        ``depth(disparity, has_value)`` gives metric depth ``B * f / (d + doffs)`` in m.

    Raises:
        DepthloopError: the file is missing or lacks what depth needs (the message names it).

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> import depthloop
        >>> # a Middlebury scene's calib.txt: cam0's f (px), doffs (px), baseline (mm)
        >>> calib = "cam0=[1000 0 50; 0 1000 40; 0 0 1]\\ndoffs=2\\nbaseline=200\\n"
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = Path(tmp, "calib.txt")
        ...     _ = path.write_text(calib)
        ...     rig = depthloop.read_calibration(path)
        >>> rig.focal_px, rig.baseline_m, rig.doffs_px
        (1000.0, 0.2, 2.0)
    """
    path = Path(path)
    if path.suffix.lower() == ".json":
        return StereoCalibration.from_camera(Camera.from_json(path), path)
    try:
        head = path.read_text(errors="replace")
    except OSError:
        head = ""  # the layout's reader names the problem
    if any(line.strip().startswith("cam0=") for line in head.splitlines()):
        return read_middlebury_calibration(path)
    return read_kitti_calibration(path)
