"""Cityscapes layout, disparity encoding, camera files and resizing: the one I/O module.

Layout: ``{root}/{kind}/{split}/{city}/{city}_{seq:06d}_{frame:06d}{suffix}``.
Disparity PNGs are uint16: ``p = 0`` is a hole, otherwise ``d = (p - 1) / 256`` pixels.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import struct
import sys
import threading
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from depthloop.errors import DepthloopError, file_error

SUFFIX = {
    "leftImg8bit": "_leftImg8bit.png",
    "rightImg8bit": "_rightImg8bit.png",
    "disparity": "_disparity.png",
    "disparity_gt": "_disparity.png",
    "camera": "_camera.json",
}
DISPARITY_SCALE = 256.0  # Cityscapes stores 256 * d + 1 in a uint16
MAX_CODE = np.iinfo(np.uint16).max
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IHDR = struct.Struct(">I4sII")  # length, b"IHDR", width, height right after the signature
PNG_CHUNK = struct.Struct(">I4s")  # each chunk: data length, type; then data and a 4-byte CRC
PNG_CRC_SIZE = 4
# A decoded image must fit in memory: 2**27 pixels is 16384 x 8192, 64x a Cityscapes frame.
MAX_IMAGE_PIXELS = 2**27
POSITIVE_CAMERA_KEYS = ("extrinsic.baseline", "intrinsic.fx", "intrinsic.fy")
STEM_PATTERN = re.compile(r"^(?P<city>.+)_(?P<seq>\d{6})_(?P<frame>\d{6})$")
FRAME_INDEX_FILE = "frames.csv"  # the prepared tree's frame index
FRAME_INDEX_COLUMNS = ["split", "city", "seq", "frame", "stem"]
# what a folder of Cityscapes layout holds at its top: an existing one may be replaced by a stage
TREE_ENTRIES = (*SUFFIX, FRAME_INDEX_FILE)


@dataclass(frozen=True, order=True)
class Frame:
    """One stereo frame of a split, identified as Cityscapes names it."""

    split: str
    city: str
    seq: int
    frame: int

    @property
    def stem(self) -> str:
        return f"{self.city}_{self.seq:06d}_{self.frame:06d}"

    @classmethod
    def from_stem(cls, split: str, stem: str) -> Frame:
        match = STEM_PATTERN.match(stem)
        if match is None:
            raise DepthloopError(
                f"{stem}: not a Cityscapes frame name (expected CITY_SEQ_FRAME with six-digit "
                "SEQ and FRAME, e.g. aachen_000000_000019); rename the file"
            )
        return cls(split, match["city"], int(match["seq"]), int(match["frame"]))


def frame_path(root: str | Path, kind: str, frame: Frame) -> Path:
    """Path of one file of a frame: ``root/kind/split/city/stem + suffix``."""
    return Path(root) / kind / frame.split / frame.city / f"{frame.stem}{SUFFIX[kind]}"


@dataclass(frozen=True)
class Camera:
    """The rectified rig: baseline in metres, intrinsics in pixels.

    Depth is ``baseline * fx / d`` m for a disparity ``d`` px. ``from_json`` reads a
    Cityscapes ``*_camera.json`` (raising ``DepthloopError`` for a missing file, a file that is
    not JSON, a missing key, a value that is not a number, or a baseline or focal length that is
    not finite and > 0); ``to_dict`` gives that file's content.

    Attributes:
        baseline: distance between the two cameras, m (``extrinsic.baseline``).
        fx: horizontal focal length, px (``intrinsic.fx``).
        fy: vertical focal length, px (``intrinsic.fy``).
        u0: principal point's column, px (``intrinsic.u0``).
        v0: principal point's row, px (``intrinsic.v0``).

    Example:
        >>> import json
        >>> import tempfile
        >>> from pathlib import Path
        >>> import depthloop
        >>> camera = depthloop.Camera(baseline=0.2, fx=2000.0, fy=2000.0, u0=1024.0, v0=512.0)
        >>> camera.baseline * camera.fx / 10.0  # depth in m at a disparity of 10 px
        40.0
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = Path(tmp, "frame_camera.json")
        ...     _ = path.write_text(json.dumps(camera.to_dict()))
        ...     depthloop.Camera.from_json(path) == camera
        True
    """

    baseline: float
    fx: float
    fy: float
    u0: float
    v0: float

    @classmethod
    def from_json(cls, path: str | Path) -> Camera:
        """Read a Cityscapes ``*_camera.json``; baseline and focal lengths must be finite, > 0."""
        try:
            data = json.loads(Path(path).read_text())
            intrinsic = data["intrinsic"]
            values = {
                "extrinsic.baseline": data["extrinsic"]["baseline"],
                **{f"intrinsic.{key}": intrinsic[key] for key in ("fx", "fy", "u0", "v0")},
            }
        except FileNotFoundError:
            raise file_error(path, "camera file missing; restore it or remove the frame") from None
        except IsADirectoryError:
            raise file_error(
                path, "is a folder, not a camera JSON file; remove or rename the folder"
            ) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise file_error(path, f"not a JSON camera file ({error})") from None
        except (KeyError, TypeError, ValueError) as error:
            raise file_error(
                path, f"camera JSON lacks extrinsic.baseline / intrinsic.fx,fy,u0,v0 ({error!r})"
            ) from None
        for key, value in values.items():
            # JSON true is not 1 m and "0.2" is text: a camera file holds numbers
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise file_error(
                    path, f"{key} must be a JSON number, found {value!r}; write it as a number"
                )
            value = values[key] = float(value)
            # depth is baseline * fx / d: a zero, negative or NaN factor gives garbage depth
            positive = key in POSITIVE_CAMERA_KEYS
            if not math.isfinite(value) or (positive and value <= 0):
                expected = "a finite number > 0" if positive else "a finite number"
                raise file_error(path, f"{key} must be {expected}, found {value!r}; fix the file")
        return cls(
            baseline=values["extrinsic.baseline"],
            fx=values["intrinsic.fx"],
            fy=values["intrinsic.fy"],
            u0=values["intrinsic.u0"],
            v0=values["intrinsic.v0"],
        )

    def to_dict(self) -> dict:
        """Cityscapes camera JSON content (no pitch/roll/yaw: the rig is level)."""
        return {
            "extrinsic": {
                "baseline": self.baseline,
                "pitch": 0.0,
                "roll": 0.0,
                "yaw": 0.0,
                "x": 0.0,
                "y": 0.0,
                "z": 0.0,
            },
            "intrinsic": {"fx": self.fx, "fy": self.fy, "u0": self.u0, "v0": self.v0},
        }

    def scaled(self, sx: float, sy: float) -> Camera:
        """The same rig seen through an image resized by ``sx`` (width) and ``sy`` (height)."""
        return Camera(self.baseline, self.fx * sx, self.fy * sy, self.u0 * sx, self.v0 * sy)


def encode_disparity(disparity: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Encode disparity in pixels as Cityscapes uint16 codes, 0 at holes.

    Each value becomes ``p = round(256 d + 1)`` (rounded in float64: in float32, ``256 d + 1``
    rounds to other codes at some ties), clipped to [0, 65535]: a disparity above
    65534 / 256 px (about 255.99, inf included) gets the top code 65535.

    Args:
        disparity: float array of any shape, usually (H, W), or a scalar: disparity in px.
        valid: optional bool array of the same shape; where False the code is 0 (a hole).

    Returns:
        uint16 codes of the same shape (a NumPy scalar for a scalar): 0 where ``valid`` is
        False, where ``disparity`` is NaN or -inf, and where it is negative enough to round
        below code 1 (``d <= -1/512`` px; a ``d`` just below 0 gets code 1, 0 px).

    Raises:
        Nothing of its own: every float value encodes (out-of-range ones clipped).

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> depthloop.encode_disparity(np.array([[1.0, 2.5], [np.nan, -1.0]]))
        array([[257, 641],
               [  0,   0]], dtype=uint16)
        >>> depthloop.encode_disparity(np.array([1.0, 2.0]), valid=np.array([True, False]))
        array([257,   0], dtype=uint16)
    """
    # in float64 (in float32, d * 256 + 1 rounds to other codes at some ties), in place in one
    # copy: about half the time of a temporary per step at 2048x1024
    d = np.array(disparity, dtype=np.float64)
    np.nan_to_num(d, copy=False, nan=-1.0)
    d *= DISPARITY_SCALE
    d += 1.0
    np.rint(d, out=d)
    np.clip(d, 0, MAX_CODE, out=d)
    codes = d.astype(np.uint16)[()]  # [()]: a scalar for a scalar, as numpy's ufuncs give
    if valid is not None:
        codes = np.where(valid, codes, np.uint16(0))
    return codes


def decode_disparity(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decode Cityscapes uint16 codes into disparity in px and a validity mask.

    Code ``p = 0`` is a hole, any other code is a measurement ``d = (p - 1) / 256`` px: code 1
    is a measured 0 px, which only ``valid`` tells from a hole.

    Args:
        codes: uint16 array of any shape, usually (H, W): Cityscapes disparity codes.

    Returns:
        ``(disparity, valid)``, both of the shape of ``codes``: ``disparity`` float32 px, 0 at
        holes; ``valid`` bool, True where the code is not 0.

    Raises:
        Nothing of its own: every uint16 code decodes.

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> disparity, valid = depthloop.decode_disparity(np.array([[0, 1, 257, 641]], np.uint16))
        >>> disparity
        array([[0. , 0. , 1. , 2.5]], dtype=float32)
        >>> valid
        array([[False,  True,  True,  True]])
    """
    valid = codes > 0
    # in place in one float32 copy (a temporary per step costs several times as long); the
    # holes' (0 - 1) / 256 < 0 is raised to 0, every measured code gives d >= 0
    disparity = codes.astype(np.float32)
    disparity -= np.float32(1.0)
    disparity /= np.float32(DISPARITY_SCALE)
    np.maximum(disparity, np.float32(0.0), out=disparity)
    return disparity, valid


def _check_png_chunks(path: Path, data: bytes) -> None:
    """Walk the chunks up to IEND, checking each CRC: a damaged file is refused before the
    decoder sees it (libpng would print its own lines). Bytes after IEND are ignored."""
    offset = len(PNG_SIGNATURE)
    while offset + PNG_CHUNK.size <= len(data):
        length, kind = PNG_CHUNK.unpack_from(data, offset)
        end = offset + PNG_CHUNK.size + length + PNG_CRC_SIZE
        if end > len(data):
            break
        crc = int.from_bytes(data[end - PNG_CRC_SIZE : end], "big")
        if zlib.crc32(data[offset + 4 : end - PNG_CRC_SIZE]) != crc:
            name = kind.decode("ascii", "backslashreplace")
            raise file_error(
                path, f"damaged PNG (chunk {name} fails its CRC check); re-copy or re-download it"
            )
        if kind == b"IEND":
            return
        offset = end
    raise file_error(path, "truncated PNG (no IEND chunk); re-copy or re-download it")


# a pipe, a FIFO, ``<(...)`` or a device: read once at best, or blocking without a writer
NOT_REGULAR = (
    "is not a regular file (a pipe, a FIFO or a device?): depthloop reads its inputs by path, "
    "more than once; save it to a file first"
)


def _png_bytes(path: Path) -> bytes:
    """The bytes of a PNG file, checked for signature, chunks and a size that fits memory."""
    if path.exists() and not (path.is_file() or path.is_dir()):
        raise file_error(path, NOT_REGULAR)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise file_error(path, "missing; check the path, or restore the file") from None
    except IsADirectoryError:
        raise file_error(path, "is a folder; give the path of a PNG file") from None
    except OSError as error:
        raise file_error(path, f"unreadable ({error.strerror}); check its permissions") from None
    if not data.startswith(PNG_SIGNATURE):
        raise file_error(
            path, "not a PNG file (wrong signature); convert it to PNG or give the PNG file"
        )
    header = data[len(PNG_SIGNATURE) : len(PNG_SIGNATURE) + PNG_IHDR.size]
    if len(header) < PNG_IHDR.size or PNG_IHDR.unpack(header)[1] != b"IHDR":
        raise file_error(path, "not a valid PNG (no IHDR header); re-copy or re-download it")
    _, _, width, height = PNG_IHDR.unpack(header)
    if width == 0 or height == 0 or width * height > MAX_IMAGE_PIXELS:
        raise file_error(
            path,
            f"PNG header claims {width}x{height} pixels (at most {MAX_IMAGE_PIXELS} are read); "
            "the file is damaged or not an image of this dataset",
        )
    _check_png_chunks(path, data)
    return data


class _QuietStderr:
    """Send file descriptor 2 to /dev/null while any thread decodes: libpng prints its own
    ``libpng error`` lines there, and the message that reaches the user is ours, naming the
    file. The redirect is process-wide, so threads decoding at once share one: the first in
    redirects, the last out restores (each saving and restoring on its own would leave fd 2 at
    /dev/null when two decodes overlap). ``visible`` holds fd 2 at the terminal for a line that
    must be seen (a decode in another thread meanwhile would send it to /dev/null)."""

    def __init__(self) -> None:
        self._lock = threading.Condition()
        self._inside = 0  # threads between enter and exit
        self._saved = -1  # the duplicate of the real fd 2 while redirected

    @contextlib.contextmanager
    def __call__(self) -> Iterator[None]:
        with self._lock:
            if self._inside == 0:
                sys.stderr.flush()
                saved = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                try:
                    os.dup2(devnull, 2)
                except BaseException:
                    os.close(saved)
                    raise
                finally:
                    os.close(devnull)
                self._saved = saved
            self._inside += 1
        try:
            yield
        finally:
            with self._lock:
                self._inside -= 1
                if self._inside == 0:
                    os.dup2(self._saved, 2)
                    os.close(self._saved)
                    self._saved = -1
                    self._lock.notify_all()

    @contextlib.contextmanager
    def visible(self) -> Iterator[None]:
        """Wait until no decode has fd 2 at /dev/null, and keep it so for the block."""
        with self._lock:
            self._lock.wait_for(lambda: self._inside == 0)
            yield
            sys.stderr.flush()


_quiet_stderr = _QuietStderr()
# ``with stderr_visible(): print(..., file=sys.stderr)``: a line no PNG decode can swallow
stderr_visible = _quiet_stderr.visible


def _imread(path: Path) -> np.ndarray:
    # decoded from bytes read by Python: no path ever reaches OpenCV (any file name works)
    data = _png_bytes(path)
    try:
        with _quiet_stderr():
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None:
        raise file_error(path, "PNG could not be decoded; re-copy or re-download it")
    return image


def read_png(path: str | Path) -> np.ndarray:
    """Decode a PNG file as stored (OpenCV's channel order and dtype), checked as every reader
    of this package checks a PNG: signature, chunks' CRCs, a size that fits memory."""
    return _imread(Path(path))


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an 8-bit colour PNG as an RGB image.

    The file is read by Python and decoded from its bytes (any file name works), after its
    signature, its chunks' CRCs and a size that fits memory (at most 2**27 pixels) are checked.

    Args:
        path: an 8-bit RGB or RGBA PNG file (e.g. ``*_leftImg8bit.png``).

    Returns:
        uint8 (H, W, 3) in RGB channel order (not OpenCV's BGR); an alpha channel is dropped.

    Raises:
        DepthloopError: the file is missing, a folder, not a regular file (a pipe), unreadable,
            not a PNG, damaged or truncated, too large, undecodable, or not 8-bit with 3 or 4
            channels (a grey or 16-bit PNG); the message names the file and the fix.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> rgb = np.zeros((2, 3, 3), np.uint8)
        >>> rgb[..., 0] = 255  # red
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/frame_leftImg8bit.png", rgb)
        ...     read = depthloop.read_rgb(f"{tmp}/frame_leftImg8bit.png")
        >>> read.dtype, read.shape, read[0, 0].tolist()
        (dtype('uint8'), (2, 3, 3), [255, 0, 0])
    """
    path = Path(path)
    image = _imread(path)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise file_error(
            path,
            f"expected an 8-bit RGB PNG, found {image.dtype} with shape {image.shape}; "
            "save the image as 8-bit RGB",
        )
    return cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2RGB)


def read_disparity(path: str | Path) -> np.ndarray:
    """Read a Cityscapes disparity PNG as uint16 codes.

    The PNG is checked as ``read_rgb`` checks one (signature, chunks' CRCs, size).

    Args:
        path: a 16-bit single-channel PNG file (e.g. ``*_disparity.png``).

    Returns:
        uint16 (H, W) Cityscapes codes: ``p = 0`` a hole, otherwise ``d = (p - 1) / 256`` px
        (``decode_disparity``).

    Raises:
        DepthloopError: the file is missing, a folder, not a regular file, unreadable, not a
            PNG, damaged or truncated, too large or undecodable, or not uint16 with one channel
            (an 8-bit picture of a map); the message names the file and the fix.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> codes = np.array([[0, 257], [513, 0]], np.uint16)  # holes, 1 px and 2 px
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/frame_disparity.png", codes)
        ...     read = depthloop.read_disparity(f"{tmp}/frame_disparity.png")
        >>> read.dtype, read.shape, np.array_equal(read, codes)
        (dtype('uint16'), (2, 2), True)
    """
    path = Path(path)
    image = _imread(path)
    if image.dtype != np.uint16 or image.ndim != 2:
        raise file_error(
            path,
            "expected a 16-bit single-channel disparity PNG (Cityscapes encoding p = 256 d + 1), "
            f"found {image.dtype} with shape {image.shape}; save the map as uint16 codes "
            "(depthloop.encode_disparity), not as an 8-bit picture",
        )
    return image


def encode_png(image: np.ndarray, compression: int | None = None) -> bytes:
    """PNG bytes of RGB uint8 (H, W, 3) or uint16 codes (H, W); the bytes cv2.imwrite writes
    (with ``compression``, zlib's level 0-9: smaller files, slower writes)."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    params = [] if compression is None else [cv2.IMWRITE_PNG_COMPRESSION, compression]
    ok, buffer = cv2.imencode(".png", image, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image.dtype} {image.shape} image as PNG")
    return buffer.tobytes()


def write_png(path: str | Path, image: np.ndarray, compression: int | None = None) -> None:
    """Write an RGB image or a map of uint16 codes as a PNG file, creating its folders.

    The bytes are those ``cv2.imwrite`` writes, written by Python (any file name works).

    Args:
        path: the PNG file to write; missing folders above it are created.
        image: uint8 (H, W, 3) RGB (converted to the file's BGR order here), or uint16 (H, W)
            Cityscapes codes (``encode_disparity``); no other dtype is checked for (OpenCV writes
            an other depth as 8 bits), so give only these.
        compression: zlib's level 0-9 (smaller files, slower writes), or None for OpenCV's
            default (as ``encode_png``).

    Returns:
        None.

    Raises:
        ValueError: OpenCV could not encode the image as PNG.
        cv2.error: OpenCV refused the image's shape (e.g. two channels).
        OSError: the file could not be written (a full disk); the error names ``path``.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> codes = depthloop.encode_disparity(np.full((4, 6), 2.5))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_png(f"{tmp}/out/frame_disparity.png", codes)
        ...     depthloop.read_disparity(f"{tmp}/out/frame_disparity.png")[0, :2]
        array([641, 641], dtype=uint16)
    """
    write_file(path, encode_png(image, compression))


def write_file(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path``, creating folders; a failed write names ``path`` (a full
    disk's ``OSError`` names no file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(path, "wb") as file:  # Python writes: no path ever reaches OpenCV
            file.write(data)
    except OSError as error:  # a failed write names no file: this one, for its message
        if error.filename is not None or error.errno is None:
            raise
        raise OSError(error.errno, error.strerror, str(path)) from None


def resize_rgb(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resize an RGB image (area averaging when shrinking)."""
    if image.shape[1] == width and image.shape[0] == height:
        return image
    shrinking = width < image.shape[1]
    interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return cv2.resize(image, (width, height), interpolation=interpolation)


def resize_disparity(
    codes: np.ndarray, width: int, height: int, mode: str = "nearest"
) -> np.ndarray:
    """Resize uint16 disparity codes; values scale with the width, holes never blend in.

    ``nearest`` picks one source pixel per output pixel. ``linear`` interpolates the valid
    values only (normalised by the interpolated mask) and keeps an output pixel valid only
    where every contributing source pixel was valid.
    """
    src_h, src_w = codes.shape
    scale = width / src_w  # disparity is in pixels of the image width
    disparity, valid = decode_disparity(codes)
    if mode == "nearest":
        resized = cv2.resize(disparity, (width, height), interpolation=cv2.INTER_NEAREST)
        resized_valid = cv2.resize(
            valid.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST
        ).astype(bool)
    elif mode == "linear":
        weight = cv2.resize(
            valid.astype(np.float32), (width, height), interpolation=cv2.INTER_LINEAR
        )
        total = cv2.resize(disparity * valid, (width, height), interpolation=cv2.INTER_LINEAR)
        resized = total / np.maximum(weight, np.float32(1e-6))
        resized_valid = weight > 1.0 - 1e-4  # all neighbours valid: no hole blended in
    else:
        raise ValueError(f"resize mode must be 'nearest' or 'linear', got {mode!r}")
    return encode_disparity(resized * scale, resized_valid)


def check_split_name(root: Path, split: str) -> None:
    """Refuse a split that is not one folder name: a path would read or write outside the tree."""
    parts = Path(split).parts if isinstance(split, str) else ()
    if len(parts) != 1 or parts[0] in (".", "..") or parts[0] != split:
        raise file_error(
            root / "leftImg8bit",
            f"split {split!r} is not a folder name inside it; a split is a name such as "
            "'train' or 'val', never a path",
        )


def check_utf8_name(path: Path, root: Path) -> None:
    """Refuse a frame whose names below ``root`` are not UTF-8 (frames.csv and DVC store text)."""
    try:
        str(path.relative_to(root)).encode("utf-8")
    except UnicodeEncodeError:
        raise file_error(
            path, "file or folder name is not valid UTF-8; rename it (Cityscapes names are ASCII)"
        ) from None


def is_hidden(relative: Path) -> bool:
    """Whether a path below a tree lies in or is a dot-entry (``.ipynb_checkpoints`` and such)."""
    return any(part.startswith(".") for part in relative.parts)


def discover_frames(
    root: str | Path,
    splits: list[str],
    kinds: tuple[str, ...] = ("leftImg8bit", "disparity", "camera"),
) -> list[Frame]:
    """List the frames of each split in a Cityscapes root; every frame must have every kind."""
    root = Path(root)
    if not (root / "leftImg8bit").is_dir():
        raise file_error(
            root,
            "not a Cityscapes layout (no leftImg8bit/ folder); point data.root at the folder "
            "holding leftImg8bit/, disparity/ and camera/",
        )
    frames: list[Frame] = []
    for split in splits:
        check_split_name(root, split)
        split_dir = root / "leftImg8bit" / split
        lefts = sorted(
            left
            for left in split_dir.glob(f"*/*{SUFFIX['leftImg8bit']}")
            if not is_hidden(left.relative_to(split_dir))
        )
        if not lefts:
            raise file_error(split_dir, f"split '{split}' has no *_leftImg8bit.png images")
        for left in lefts:
            check_utf8_name(left, root)
            try:
                frame = Frame.from_stem(split, left.name[: -len(SUFFIX["leftImg8bit"])])
            except DepthloopError as error:
                problem = str(error).split(": ", 1)[1]
                raise file_error(left, f"{problem} or move it out of the tree") from None
            if frame.city != left.parent.name:
                raise file_error(left, f"lies in folder {left.parent.name}, not its city")
            for kind in kinds:
                path = frame_path(root, kind, frame)
                if path.is_dir():
                    raise file_error(
                        path, f"is a folder, not the {kind} file of frame {frame.stem}; remove it"
                    )
                if not path.is_file():
                    raise file_error(
                        path,
                        f"missing; frame {frame.stem} has a left image but no {kind} file "
                        "(remove the frame or restore the file)",
                    )
            frames.append(frame)
    return frames


def write_frame_index(path: str | Path, frames: list[Frame]) -> None:
    """Write the frame index CSV (split, city, seq, frame, stem)."""
    rows = [(f.split, f.city, f.seq, f.frame, f.stem) for f in frames]
    pd.DataFrame(rows, columns=FRAME_INDEX_COLUMNS).to_csv(path, index=False)


def read_frame_index(path: str | Path, splits: list[str] | None = None) -> list[Frame]:
    """Read the frame index CSV, optionally keeping only some splits (in index order)."""
    try:
        table = pd.read_csv(path, dtype={"split": str, "city": str})
    except FileNotFoundError:
        raise file_error(path, "frame index missing; run the prepare stage first") from None
    missing = set(FRAME_INDEX_COLUMNS) - set(table.columns)
    if missing:
        raise file_error(path, f"frame index lacks columns {sorted(missing)}")
    frames = [
        Frame(row.split, row.city, int(row.seq), int(row.frame))
        for row in table.itertuples(index=False)
    ]
    if splits is not None:
        frames = [frame for frame in frames if frame.split in splits]
    return frames
