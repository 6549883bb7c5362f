"""Plain disparity maps: a NumPy ``.npy`` file of floats, as a user's own rig writes them.

The encoding: one 2-D array (H, W) of float16, float32 or float64 disparity in pixels, saved by
``np.save`` (no pickled objects); a pixel holding 0, NaN, inf or a negative value is a hole,
every other value is a measured disparity. Writing keeps the array's dtype, so what was read
is written back bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthloop.errors import file_error

NPY_MAGIC = b"\x93NUMPY"  # the first bytes of every .npy file
# the smallest disparity a filled hole is written with: 0 would read back as a hole
MIN_FILLED_PX = 1.0 / 256.0


def read_npy(path: str | Path) -> np.ndarray:
    """Read a plain float disparity map.

    Args:
        path: the ``.npy`` file.

    Returns:
        float (H, W) in px, as stored (float16, float32 or float64); 0, NaN, inf and negative
        values are holes.

    Raises:
        DepthloopError: the file is missing, not a ``.npy`` array, holds pickled objects, or is
            not a 2-D float array; the message names the file and the fix.
    """
    path = Path(path)
    try:
        values = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise file_error(path, "missing; check the path, or restore the file") from None
    except IsADirectoryError:
        raise file_error(path, "is a folder; give the path of a .npy file") from None
    except (ValueError, OSError, EOFError) as error:
        raise file_error(
            path,
            f"not a NumPy .npy array ({error}); save the map with np.save(path, disparity) as a "
            "2-D float array",
        ) from None
    if not isinstance(values, np.ndarray):  # np.load of a .npz gives an archive
        raise file_error(path, "is a .npz archive, not one .npy array; save one map per file")
    if values.ndim != 2 or values.dtype.kind != "f":
        raise file_error(
            path,
            f"expected a 2-D float disparity map (H, W) in px, found {values.dtype} with shape "
            f"{values.shape}; save it as np.save(path, disparity.astype(np.float32))",
        )
    return values


def decode_npy(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A plain map's (disparity float32 px with 0 at holes, valid bool), both (H, W)."""
    valid = np.isfinite(values) & (values > 0)
    return np.where(valid, values, 0).astype(np.float32), valid


def encode_npy_values(disparity: np.ndarray, like: np.ndarray) -> np.ndarray:
    """Disparity in px as a plain map of ``like``'s dtype; a value below ``MIN_FILLED_PX``
    is raised to it, so a filled pixel never reads back as a hole."""
    return np.maximum(np.asarray(disparity), MIN_FILLED_PX).astype(like.dtype)
