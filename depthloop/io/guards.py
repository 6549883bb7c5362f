"""What an output may replace: the one place that decides whether an output may be written.

``check_output`` (the ``depthloop`` command) and ``check_stage_outputs`` (the pipeline stages)
refuse, before any work, an output that is, holds or lies in an input (every input resolved,
with the symbolic links inside its tree), the working folder, the home folder or the code, and
one over a folder the writer did not write: the command's folders hold ``MARKER``, a stage's
folder may hold only the entries that stage writes (pipeline outputs get no marker, so their
DVC hashes stay those of their data); an existing file must look like one depthloop writes
(``WRITTEN_FILES``: the format sniffers). How the output is then written is
``depthloop.io.atomic``.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from depthloop.errors import file_error
from depthloop.io.temporaries import remove_stale

MARKER = ".depthloop-output"  # in every folder the depthloop command writes


def _is_within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def normalised(path: str | Path) -> Path:
    """``path`` absolute, its folders' links and ``.`` / ``..`` resolved; a last-name link stays.

    ``typo/../out`` is ``out`` (no ``typo/`` is created) and ``..`` is the parent folder itself.
    """
    path = Path(path)
    if path.name in ("", ".."):
        return path.resolve()
    return path.parent.resolve() / path.name


def input_locations(path: Path) -> set[Path]:
    """Where the data of input ``path`` really lies: its resolved path and, for a folder, the
    resolved target of every symbolic link inside its tree (followed into linked folders)."""
    locations, pending = set(), [path]
    while pending:
        resolved = pending.pop().resolve()
        if resolved in locations:
            continue
        locations.add(resolved)
        if not resolved.is_dir():
            continue
        for folder, names, files in os.walk(resolved):
            for name in [*names, *files]:
                entry = Path(folder) / name
                if entry.is_symlink():
                    pending.append(entry)
    return locations


def protected_folders() -> list[Path]:
    """Folders no output may be or hold: the working folder, the home folder and this code."""
    code = Path(__file__).resolve().parents[2]  # the checkout holding the depthloop package
    return [Path.cwd().resolve(), Path.home().resolve(), code]


def check_not_protected(path: Path) -> None:
    """Refuse an output that is or holds the working folder, the home folder or this code."""
    target = normalised(path)  # the path itself, not what a link points to
    for folder in protected_folders():
        if _is_within(folder, target):
            raise file_error(
                path,
                f"is or holds {folder} (the working folder, the home folder or the depthloop "
                "code), which is never replaced; give a new folder as the output",
            )


def holds_marker(path: Path) -> bool:
    """Whether ``path`` is a real folder the depthloop command wrote (it holds ``MARKER``)."""
    return path.is_dir() and not path.is_symlink() and (path / MARKER).is_file()


def check_output(
    path: Path,
    inputs: Iterable[Path | None],
    *,
    overwrite: bool,
    folder: bool,
    suffix: str | None = None,
) -> None:
    """Refuse an output of the depthloop command that would destroy data.

    The output (``normalised`` first) must not be, hold or lie in an input, nor be or hold a
    protected folder; an existing output needs ``overwrite``, must be of the kind written
    (folder or file), not a symbolic link, and a folder must hold ``MARKER``, a file must look
    like one depthloop writes (``WRITTEN_FILES``). A file output must end in ``suffix``.
    """
    check_not_protected(path)
    given, path = path, normalised(path)
    remove_stale(path, folder)  # and put back an output whose replacing run was killed
    target = path.resolve()
    _check_not_an_input(given, target, inputs)
    if not folder and suffix is not None and path.suffix.lower() != suffix:
        raise file_error(given, f"output of one frame or model must be a {suffix} file")
    if not (path.exists() or path.is_symlink()):
        return
    if not overwrite:
        raise file_error(given, "exists; pass --overwrite to replace it")
    if path.is_symlink():
        raise file_error(
            given, f"is a symbolic link to {target}; give that path itself, or remove the link"
        )
    if path.is_dir() != folder:
        found, expected = ("a folder", "a file") if path.is_dir() else ("a file", "a folder")
        raise file_error(given, f"is {found}, but this command writes {expected}")
    if folder and not holds_marker(path):
        raise file_error(
            given,
            f"was not written by depthloop (no {MARKER} file in it), so --overwrite does not "
            "replace it; move or delete it yourself, or choose a new output folder",
        )
    looks_written, kind = WRITTEN_FILES.get(path.suffix.lower(), (None, ""))
    if not folder and looks_written is not None and not looks_written(path):
        raise file_error(
            given,
            f"is not {kind} (what depthloop writes here), so --overwrite does not replace it; "
            "move or delete it yourself, or choose a new output file",
        )


PNG_HEADER = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR"  # signature, then the IHDR chunk
PNG_GREY16 = (16, 0)  # IHDR bit depth and colour type of a uint16 map (disparity, confidence)
# metadata keys every model ``export-onnx`` writes (depthloop.network.export.metadata)
ONNX_METADATA_KEYS = {"kind", "target_scale", "model_args"}


def _head(path: Path, size: int) -> bytes:
    with open(path, "rb") as file:
        return file.read(size)


def _is_grey16_png(path: Path) -> bool:
    head = _head(path, len(PNG_HEADER) + 10)  # then width, height, bit depth, colour type
    return (
        head.startswith(PNG_HEADER)
        and len(head) == len(PNG_HEADER) + 10
        and (tuple(head[-2:]) == PNG_GREY16)
    )


def _is_onnx(path: Path) -> bool:
    """Whether ``path`` parses as a valid ONNX model carrying the metadata ``export-onnx``
    writes (a text file that merely starts like a protobuf does not)."""
    import onnx  # here: it takes about a second to import, and only --overwrite of .onnx needs it

    try:
        model = onnx.load(str(path), load_external_data=False)
        onnx.checker.check_model(model)
    except Exception:  # any failure to parse or to check: not a model
        return False
    keys = {prop.key for prop in model.metadata_props}
    return ONNX_METADATA_KEYS <= keys


def _is_grey_pfm(path: Path) -> bool:
    """Whether ``path`` starts like a one-channel PFM map (``Pf`` and whitespace)."""
    head = _head(path, 3)
    return head[:2] == b"Pf" and head[2:3].isspace()


def _is_float_npy(path: Path) -> bool:
    """Whether ``path`` is a ``.npy`` file of one 2-D float array (a map or a depth)."""
    import numpy as np  # here: only --overwrite of a .npy output needs it

    try:
        values = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError):
        return False
    return isinstance(values, np.ndarray) and values.ndim == 2 and values.dtype.kind == "f"


# suffix -> (whether an existing file could be depthloop's, what that is in words)
WRITTEN_FILES = {
    ".png": (_is_grey16_png, "a 16-bit single-channel PNG"),
    ".onnx": (_is_onnx, "an ONNX model depthloop exported"),
    ".pfm": (_is_grey_pfm, "a one-channel PFM map"),
    ".npy": (_is_float_npy, "a 2-D float .npy array"),
}


def _check_not_an_input(path: Path, target: Path, inputs: Iterable[Path | None]) -> None:
    """Refuse an output (``target``: its normalised, resolved path) that is, holds or lies in an
    input or in what a symbolic link inside an input's tree points to."""
    for source in filter(None, inputs):
        for location in sorted(input_locations(source)):
            if _is_within(target, location) or _is_within(location, target):
                reached = "" if location == source.resolve() else f" (reached as {location})"
                raise file_error(
                    path,
                    f"is, holds or lies inside the input {source}{reached}; write somewhere else",
                )


def _overlap(a: Path, b: Path) -> bool:
    return _is_within(a, b) or _is_within(b, a)


def check_stage_outputs(
    inputs: Iterable[Path | None],
    folders: Sequence[tuple[Path, tuple[str, ...]]] = (),
    files: Sequence[tuple[Path, str]] = (),
) -> None:
    """Refuse, before any work, outputs of a pipeline stage that would destroy data.

    ``folders`` pairs each folder output with the glob patterns of the entries the stage writes at
    its top (an existing folder holding anything else was not written by the stage and is never
    replaced); ``files`` pairs each file output with its suffix. No output may be, hold or lie in
    an input or another output, nor be or hold a protected folder.
    """
    inputs = list(inputs)
    outputs = [path for path, _ in [*folders, *files]]  # a path given twice is caught below
    targets = []
    for path in outputs:
        check_not_protected(path)
        targets.append(normalised(path).resolve())
        _check_not_an_input(path, targets[-1], inputs)
    for index, path in enumerate(outputs):
        for other, other_target in zip(outputs[index + 1 :], targets[index + 1 :], strict=True):
            if _overlap(targets[index], other_target):
                raise file_error(
                    path, f"is, holds or lies inside the output {other}; give each its own path"
                )
    for path, entries in folders:
        remove_stale(normalised(path), is_dir=True)  # and put back an interrupted replace
        _check_stage_folder(path, normalised(path), entries)
    for path, suffix in files:
        if path.suffix.lower() != suffix:
            raise file_error(path, f"this output is a {suffix} file; give a path ending {suffix}")
        if normalised(path).is_dir() and not normalised(path).is_symlink():
            raise file_error(path, f"is a folder; give the path of the {suffix} file to write")


def _check_stage_folder(given: Path, path: Path, entries: tuple[str, ...]) -> None:
    """Refuse an existing folder output holding an entry the stage does not write."""
    if not (path.exists() or path.is_symlink()):
        return  # what dvc repro leaves: it removes a stage's outputs before running it
    if path.is_symlink():
        raise file_error(
            given, f"is a symbolic link to {path.resolve()}; give that path, or remove the link"
        )
    if not path.is_dir():
        raise file_error(given, "is a file, but this stage writes a folder; give a folder path")
    strays = sorted(
        entry.name
        for entry in path.iterdir()
        if not any(fnmatch.fnmatchcase(entry.name, pattern) for pattern in entries)
    )
    if strays:
        listed = ", ".join(strays[:3]) + (", ..." if len(strays) > 3 else "")
        raise file_error(
            given,
            f"holds {listed}, which this stage does not write, so it was not written by this "
            "stage and is not replaced; move or delete it yourself, or give a new folder",
        )
