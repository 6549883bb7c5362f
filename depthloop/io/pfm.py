"""PFM (Portable Float Map) disparity files, as Middlebury 2014 / 2021 and ETH3D store them.

The encoding (Middlebury's ``readPFM`` / ``writePFM``, and Paul Debevec's original PFM page):

- a text header of three whitespace-separated fields: ``Pf`` (one channel; ``PF`` is three,
  a colour image, never a disparity map), ``WIDTH HEIGHT``, and a scale whose **sign** gives
  the byte order of the data (negative: little-endian, positive: big-endian); its magnitude is
  not applied to the values (Middlebury's own reader ignores it), and one whitespace byte ends
  the header;
- then exactly ``WIDTH * HEIGHT`` float32 values, rows stored **bottom to top**;
- ``inf`` marks a pixel without a disparity (Middlebury); any value that is not finite (inf,
  NaN) or is negative is read as a hole, every other value is a measured disparity in pixels.

The values are returned as stored, in their own byte order (``<f4`` or ``>f4``), top row first,
so writing what was read gives the same bytes for every pixel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.errors import file_error

GREY_MAGIC = b"Pf"  # one channel: a disparity map
COLOUR_MAGIC = b"PF"  # three channels: a colour image
HEADER_FIELDS = 4  # magic, width, height, scale
# the header is a few dozen bytes; a file whose first bytes hold no complete header is broken
MAX_HEADER_BYTES = 256
LITTLE_ENDIAN, BIG_ENDIAN = "<f4", ">f4"
FIX = "re-export the map as a one-channel PFM (Pf), e.g. with Middlebury's writePFM"


def _header(path: Path, data: bytes) -> tuple[int, int, float, int]:
    """(width, height, scale, offset of the first value) of a PFM file's bytes."""
    fields: list[bytes] = []
    offset = 0
    head = data[:MAX_HEADER_BYTES]
    while len(fields) < HEADER_FIELDS:
        while offset < len(head) and head[offset : offset + 1].isspace():
            offset += 1
        end = offset
        while end < len(head) and not head[end : end + 1].isspace():
            end += 1
        if end == offset or end >= len(head):
            raise file_error(path, f"broken PFM header (expected 'Pf WIDTH HEIGHT SCALE'); {FIX}")
        fields.append(head[offset:end])
        offset = end
    offset += 1  # the one whitespace byte that ends the header
    magic, width_text, height_text, scale_text = fields
    if magic == COLOUR_MAGIC:
        raise file_error(
            path, "is a three-channel PFM (PF, a colour image), not a disparity map; " + FIX
        )
    if magic != GREY_MAGIC:
        shown = magic[:8].decode("ascii", "backslashreplace")
        raise file_error(path, f"broken PFM header: starts with {shown!r}, not 'Pf'; {FIX}")
    try:
        width, height, scale = int(width_text), int(height_text), float(scale_text)
    except ValueError:
        raise file_error(
            path, "broken PFM header: width, height and scale must be numbers; " + FIX
        ) from None
    if width < 1 or height < 1 or scale == 0 or not np.isfinite(scale):
        raise file_error(
            path,
            f"broken PFM header: size {width}x{height} and scale {scale} (a positive size and a "
            f"non-zero scale whose sign gives the byte order); {FIX}",
        )
    return width, height, scale, offset


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a one-channel PFM map as stored (Middlebury's and ETH3D's disparity maps).

    The scale's magnitude is not applied (Middlebury's own reader ignores it); the values are
    kept in the file's byte order, so writing what was read gives the same bytes per pixel.

    Args:
        path: the ``.pfm`` file (header ``Pf``, ``WIDTH HEIGHT``, scale; rows bottom to top).

    Returns:
        float32 (H, W) disparity in px, top row first, in the file's byte order (``<f4``
        where the scale is negative, ``>f4`` where positive); inf, NaN and negative values are
        holes (Middlebury's hole is inf).

    Raises:
        DepthloopError: the file is missing, a folder or unreadable, its header is broken or
            names three channels (``PF``, a colour image), or its size does not match its
            data; the message names the file.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import depthloop
        >>> values = np.array([[1.5, np.inf], [0.25, 3.0]], np.float32)  # inf: a hole
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_pfm(f"{tmp}/disp0.pfm", values)
        ...     read = depthloop.read_pfm(f"{tmp}/disp0.pfm")
        >>> read.dtype.str, read.shape, read[0].tolist()
        ('<f4', (2, 2), [1.5, inf])
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise file_error(path, "missing; check the path, or restore the file") from None
    except IsADirectoryError:
        raise file_error(path, "is a folder; give the path of a PFM file") from None
    except OSError as error:
        raise file_error(path, f"unreadable ({error.strerror}); check its permissions") from None
    width, height, scale, offset = _header(path, data)
    expected = width * height * 4
    if len(data) - offset != expected:
        raise file_error(
            path,
            f"PFM header says {width}x{height} (float32: {expected} bytes of data), but the file "
            f"holds {len(data) - offset}; the file is truncated or its header is wrong, {FIX}",
        )
    dtype = LITTLE_ENDIAN if scale < 0 else BIG_ENDIAN
    values = np.frombuffer(data, dtype, width * height, offset).reshape(height, width)
    return values[::-1].copy()  # stored bottom row first


def encode_pfm(values: np.ndarray) -> bytes:
    """The bytes of a one-channel PFM file holding ``values``.

    Args:
        values: float32 (H, W), top row first; its byte order (``<f4`` or ``>f4``) is kept,
            the scale written as -1 (little-endian) or 1 (big-endian).

    Returns:
        The header ``Pf\\nW H\\nSCALE\\n`` and the rows bottom to top.
    """
    if values.ndim != 2 or values.dtype.kind != "f" or values.dtype.itemsize != 4:
        raise ValueError(f"a PFM map is float32 (H, W), got {values.dtype} {values.shape}")
    little = values.dtype.byteorder == "<" or (
        values.dtype.byteorder in ("=", "|") and np.little_endian
    )
    height, width = values.shape
    header = f"Pf\n{width} {height}\n{-1.0 if little else 1.0}\n".encode("ascii")
    stored = values.astype(LITTLE_ENDIAN if little else BIG_ENDIAN, copy=False)
    return header + np.ascontiguousarray(stored[::-1]).tobytes()


def write_pfm(path: str | Path, values: np.ndarray) -> None:
    """Write a one-channel float32 map as a PFM file, creating its folders.

    Args:
        path: the ``.pfm`` file to write; missing folders above it are created.
        values: float32 (H, W) disparity in px, top row first, inf at holes (Middlebury's);
            its byte order (``<f4`` or ``>f4``) is kept, the scale written as -1
            (little-endian) or 1 (big-endian), the rows bottom to top (``encode_pfm``).

    Returns:
        None.

    Raises:
        ValueError: ``values`` is not float32 (H, W).
        OSError: the file could not be written.

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> import numpy as np
        >>> import depthloop
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     depthloop.write_pfm(f"{tmp}/scene/disp0.pfm", np.ones((1, 2), "<f4"))
        ...     Path(tmp, "scene", "disp0.pfm").read_bytes()[:12]  # the header
        b'Pf\\n2 1\\n-1.0\\n'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(encode_pfm(values))


def decode_pfm(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A PFM map's (disparity float32 px with 0 at holes, valid bool), both (H, W).

    A hole is a value that is not finite (Middlebury's inf) or negative.
    """
    valid = np.isfinite(values) & (values >= 0)
    return np.where(valid, values, 0).astype(np.float32), valid


def encode_pfm_values(disparity: np.ndarray, like: np.ndarray) -> np.ndarray:
    """Disparity in px (float, (H, W)) as PFM values of ``like``'s dtype and byte order."""
    return np.asarray(disparity).astype(like.dtype)
