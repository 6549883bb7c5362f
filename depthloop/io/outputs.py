"""Atomic outputs: a folder or file appears complete or not at all, and replaces only what it may.

Every temporary ``.tmp-NAME.XXXXXXXX`` has a lock file beside it (the same name + ``.lock``)
that its writer holds with ``fcntl.flock`` for as long as it lives, and a temporary folder holds
``TMP_MARKER`` from its creation until its commit. A name is no proof: the lock and the marker
hold ``temporary_proof`` of their own entry (``TMP_TOKEN`` and the entry's name), which only
this module writes. A later write of the same output sweeps only what provably is an abandoned
temporary (``may_sweep``): beside a free lock holding its proof (its writer was killed: SIGKILL
skips cleanup), a regular file, or a real folder holding its proof or nothing at all (a writer
killed between the folder and its marker); without such a lock, only a real folder holding its
proof. Nothing is read or removed through a symbolic link. A concurrent run's live temporary,
and a user's own ``.tmp-...`` file, folder or lock, are never touched.

``atomic_dirs`` / ``atomic_files`` commit several outputs (a fill and its confidence) both or
neither: each commit can be undone, and a failed later one undoes the earlier ones.

``check_output`` (the ``depthloop`` command) and ``check_stage_outputs`` (the pipeline stages)
are the places that decide whether an output may be written at all: never over an input (every
input is resolved, with the symbolic links inside its tree), the working folder, the home folder
or the code, and never over a folder the writer did not write: the command's folders hold the
``MARKER`` file, a stage's folder may hold only the entries that stage writes (pipeline outputs
get no marker, so their DVC hashes stay those of their data).

A replaced folder is swapped with its new version in one ``renameat2(RENAME_EXCHANGE)`` where
the OS has one; elsewhere the two renames run with the stop signals deferred, and a run killed
between them leaves the old output beside its temporary, which the next run puts back.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import fnmatch
import functools
import glob
import json
import math
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

from depthloop.errors import DepthloopError, file_error, stop_signals_deferred

TMP_PREFIX = ".tmp-"
TMP_RANDOM = "?" * 8  # the random part tempfile.mkstemp puts in a name
LOCK_SUFFIX = ".lock"  # beside each temporary; held by its writer while it is alive
OLD_SUFFIX = ".old"  # the output being replaced, between the two renames of a commit
MARKER = ".depthloop-output"  # in every folder the depthloop command writes
MARKER_TEXT = "written by the depthloop command; its --overwrite may replace this folder\n"
# in every temporary folder from its creation until its commit: what proves a lock-less
# ``.tmp-...`` folder is depthloop's own (a user's folder of that name never holds it)
TMP_MARKER = ".depthloop-temporary"
# what a temporary's lock and its folder's marker hold, before the entry's own name: a user's
# look-alike holds something else (or is empty), so the sweep leaves it
TMP_TOKEN = "depthloop-temporary 7c2f4e9a-unfinished-output-removed-by-its-next-write"
RENAME_EXCHANGE = 2  # renameat2 flag (linux/fs.h): swap two paths in one step
AT_FDCWD = -100  # renameat2: paths relative to the working folder
CREATE_MODE = 0o666  # files and folders get the user's umask like any other
FOLDER_MODE = 0o777

# errno -> (what went wrong, what to do), for the one-line message of a failed write
WRITE_ERRORS = {
    errno.ENOSPC: ("no space left on device", "free some space and re-run"),
    errno.EDQUOT: ("disk quota exceeded", "free some space and re-run"),
    errno.EROFS: ("read-only file system", "choose an output on a writable file system"),
    errno.EACCES: ("permission denied", "choose an output you may write"),
    errno.EPERM: ("operation not permitted", "choose an output you may write"),
    errno.ENAMETOOLONG: ("file name too long", "choose a shorter output path"),
    errno.EFBIG: ("file too large for this file system", "choose another file system"),
}


def write_error(path: str | Path, error: OSError) -> DepthloopError:
    """The error for a failed write of ``path``: the cause in words, and that nothing was kept."""
    generic = (error.strerror or str(error), "check the path")
    cause, fix = generic if error.errno is None else WRITE_ERRORS.get(error.errno, generic)
    return file_error(path, f"could not be written: {cause}; nothing was written ({fix})")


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
    _remove_stale(path, folder)  # and put back an output whose replacing run was killed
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
        _remove_stale(normalised(path), is_dir=True)  # and put back an interrupted replace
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


def _make_parents(path: Path) -> list[Path]:
    """Create the missing parent folders of ``path``; return those created, outermost first."""
    missing = []
    for parent in [path.parent, *path.parent.parents]:
        if parent.is_dir():
            break
        if parent.exists() or parent.is_symlink():
            raise file_error(path, f"cannot be created: {parent} is a file, not a folder")
        missing.append(parent)
    created = []
    try:
        for parent in reversed(missing):
            parent.mkdir(FOLDER_MODE)
            created.append(parent)
    except FileExistsError:
        pass  # a concurrent run made it
    except OSError as error:
        _remove_parents(created)
        raise write_error(path, error) from None
    return created


def _remove_parents(created: list[Path]) -> None:
    for parent in reversed(created):
        with contextlib.suppress(OSError):
            parent.rmdir()  # only if still empty


def _remove(path: Path) -> None:
    """Remove a temporary (folder, file or link), if it is there."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _temporaries(path: Path, is_dir: bool) -> str:
    """The glob of ``path``'s temporaries (without the lock suffix)."""
    if is_dir:
        return f"{TMP_PREFIX}{glob.escape(path.name)}.{TMP_RANDOM}"
    return f"{TMP_PREFIX}{glob.escape(path.stem)}.{TMP_RANDOM}{glob.escape(path.suffix)}"


def temporary_proof(name: str) -> bytes:
    """What the lock ``name`` (or the ``TMP_MARKER`` of the temporary folder ``name``) holds:
    ``TMP_TOKEN`` and that name, so a copy of another temporary's proves nothing."""
    return TMP_TOKEN.encode() + b" " + os.fsencode(name) + b"\n"


def holds_proof(path: Path, name: str) -> bool:
    """Whether ``path`` is a regular file (not a link, not a pipe) holding exactly
    ``temporary_proof(name)``."""
    expected = temporary_proof(name)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False  # missing, a link, unreadable
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        return os.read(fd, len(expected) + 1) == expected
    except OSError:
        return False
    finally:
        os.close(fd)


def may_sweep(is_dir: bool, beside_lock: bool, proven: bool, empty: bool) -> bool:
    """Whether the sweep may delete a ``.tmp-`` entry of an output whose writer is gone.

    ``beside_lock``: a free lock holding its proof is beside it (``holds_proof``); ``proven``: a
    folder's ``TMP_MARKER`` holds its proof; ``empty``: a folder holds no entry at all. A file
    only beside such a lock (a bare ``.tmp-NAME.XXXXXXXX.png`` may be anyone's); a folder if it
    holds its proof, or beside such a lock if it is empty (its writer was killed between
    making it and marking it). A user's empty folder, or one holding only folders, without
    that lock is theirs.
    """
    if not is_dir:
        return beside_lock
    return proven or (beside_lock and empty)


def _sweep(entry: Path, is_dir: bool, beside_lock: bool) -> None:
    """Delete ``entry`` if it is there and ``may_sweep`` says it is an abandoned temporary;
    a link, a pipe or a device is never ours."""
    try:
        mode = os.lstat(entry).st_mode
    except OSError:
        return
    if not (stat.S_ISDIR(mode) if is_dir else stat.S_ISREG(mode)):
        return  # a link, or a folder where a file's temporary would be (the reverse): not ours
    proven = is_dir and holds_proof(entry / TMP_MARKER, entry.name)
    try:
        empty = is_dir and not os.listdir(entry)
    except OSError:
        return
    if may_sweep(is_dir, beside_lock, proven, empty):
        _remove(entry)


def _open_proven_lock(lock: Path) -> int | None:
    """A descriptor of ``lock`` if it holds its proof and no live writer holds it (now held
    here); None otherwise."""
    if not holds_proof(lock, lock.name):
        return None  # a user's file of that name, or a writer that has not written it yet
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None  # its writer just finished
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None  # a live writer holds it
    return fd


def _remove_stale(path: Path, is_dir: bool) -> None:
    """Delete the abandoned temporaries of ``path`` (``may_sweep``); a live writer's stay."""
    pattern = _temporaries(path, is_dir)
    for lock in path.parent.glob(pattern + LOCK_SUFFIX):
        fd = _open_proven_lock(lock)
        if fd is None:
            continue
        try:
            tmp = lock.with_name(lock.name[: -len(LOCK_SUFFIX)])
            old = tmp.with_name(tmp.name + OLD_SUFFIX)
            old_is_dir = old.is_dir() and not old.is_symlink()
            if is_dir and old_is_dir and not (path.exists() or path.is_symlink()):
                # killed between the two renames: the old output is put back (a rename, which
                # loses nothing)
                os.rename(old, path)
                if holds_proof(path / TMP_MARKER, old.name):
                    (path / TMP_MARKER).unlink()
            _sweep(tmp, is_dir, beside_lock=True)
            _sweep(old, is_dir, beside_lock=True)
            lock.unlink(missing_ok=True)
        finally:
            os.close(fd)
    for stale in path.parent.glob(pattern):
        # a writer makes its lock before its temporary and removes it after: no lock, no writer;
        # then only a folder's own proof says it is ours
        if not os.path.lexists(stale.with_name(stale.name + LOCK_SUFFIX)):
            _sweep(stale, is_dir, beside_lock=False)


def _locked_name(path: Path, is_dir: bool) -> tuple[int, Path]:
    """A held lock file beside ``path`` and the temporary name it guards (not created yet)."""
    suffix = "" if is_dir else path.suffix
    stem = path.name if is_dir else path.stem
    while True:
        fd, name = tempfile.mkstemp(
            prefix=f"{TMP_PREFIX}{stem}.", suffix=suffix + LOCK_SUFFIX, dir=path.parent
        )
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            os.write(fd, temporary_proof(os.path.basename(name)))  # from now on, provably ours
        except OSError:  # a full disk: no lock left behind that nothing could prove
            os.close(fd)
            with contextlib.suppress(OSError):
                os.unlink(name)
            raise
        try:
            if os.stat(name).st_ino == os.fstat(fd).st_ino:
                return fd, Path(name[: -len(LOCK_SUFFIX)])
        except FileNotFoundError:
            pass  # a sweep took it between mkstemp and flock: take another
        os.close(fd)


def _mark_temporary(folder: Path) -> None:
    """Write ``TMP_MARKER`` (its proof) into ``folder``: from now on the sweep may remove it."""
    with contextlib.suppress(OSError):  # an unwritable folder is left for its owner
        (folder / TMP_MARKER).write_bytes(temporary_proof(folder.name))


def _unmark(folder: Path) -> None:
    (folder / TMP_MARKER).unlink(missing_ok=True)


def _write_error_inside(
    error: OSError, temporaries: Sequence[Path], paths: Sequence[Path]
) -> DepthloopError | None:
    """The ``write_error`` of a failed write into one of ``temporaries``, naming its output
    (the first output for a full disk, which every one shares); None for any other error."""
    name = str(error.filename or "")
    for tmp, path in zip(temporaries, paths, strict=True):
        if name.startswith(str(tmp)):
            return write_error(path, error)
    return write_error(paths[0], error) if error.errno in WRITE_ERRORS else None


@contextlib.contextmanager
def _temporary(path: Path, is_dir: bool) -> Iterator[Path]:
    """A fresh locked temporary beside ``path``; removed, with its lock, on the way out.

    A temporary folder holds ``TMP_MARKER`` until its commit. Write errors inside the block (a
    full disk, a read-only file system) become one ``DepthloopError`` naming ``path``, not the
    temporary.
    """
    if path.is_dir() != is_dir and path.exists() and not path.is_symlink():
        found = "a folder" if path.is_dir() else "a file"
        raise file_error(path, f"is {found}; give the path of a {'folder' if is_dir else 'file'}")
    created = _make_parents(path)
    tmp = None
    try:
        _remove_stale(path, is_dir)
        fd, tmp = _locked_name(path, is_dir)
    except OSError as error:
        _remove_parents(created)
        raise write_error(path, error) from None
    lock = tmp.with_name(tmp.name + LOCK_SUFFIX)
    ok = False
    try:
        if is_dir:
            tmp.mkdir(FOLDER_MODE)
            (tmp / TMP_MARKER).write_bytes(temporary_proof(tmp.name))
        else:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, CREATE_MODE))
        yield tmp
        ok = True
    except OSError as error:
        converted = _write_error_inside(error, [tmp], [path])
        if converted is not None:
            raise converted from None
        raise
    finally:
        _remove(tmp)
        _remove(tmp.with_name(tmp.name + OLD_SUFFIX))
        lock.unlink(missing_ok=True)
        os.close(fd)
        if not ok:
            _remove_parents(created)


def _appeared(path: Path) -> DepthloopError:
    return file_error(
        path,
        "appeared while this run was writing it (another run at the same time?); it was left as "
        "it is and this run's result was discarded; pass --overwrite to replace it",
    )


Undo = Callable[[], None]  # puts back what one commit replaced


def _commit_dir(tmp: Path, path: Path, replace: bool, marker: bool) -> Undo:
    """Rename ``tmp`` to ``path`` (an existing ``path`` is replaced only if allowed); return
    what undoes it."""
    _unmark(tmp)  # the committed folder is the output, not a temporary
    if path.exists() or path.is_symlink():
        if not replace:
            raise _appeared(path)
        check_not_protected(path)
        if marker and not holds_marker(path):
            raise file_error(path, f"is no longer a folder depthloop wrote (no {MARKER}); kept")
        _swap(tmp, path)
        _mark_temporary(tmp)  # it holds the old output now: the temporary's cleanup removes it

        def swap_back() -> None:
            _unmark(tmp)
            _swap(tmp, path)
            _mark_temporary(tmp)

        return swap_back
    try:
        os.rename(tmp, path)
    except OSError as error:
        if error.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
            raise _appeared(path) from None
        raise
    return lambda: os.rename(path, tmp)


def _swap(tmp: Path, path: Path) -> None:
    """Exchange ``tmp`` and ``path`` (both existing): in one step where the OS can."""
    if not _exchange(tmp, path):
        _replace_in_two_renames(tmp, path)


def _exchange(tmp: Path, path: Path) -> bool:
    """Swap ``tmp`` and ``path`` in one step (Linux ``renameat2``); False where there is none."""
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if not sys.platform.startswith("linux") or renameat2 is None:
        return False
    if renameat2(AT_FDCWD, os.fsencode(tmp), AT_FDCWD, os.fsencode(path), RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):  # an old kernel or file system
        return False
    raise OSError(code, os.strerror(code), str(path))


def _replace_in_two_renames(tmp: Path, path: Path) -> None:
    """``path`` -> ``tmp.old``, ``tmp`` -> ``path``, then the old one back to ``tmp``; no stop
    signal lands in between (SIGKILL can: the next run's sweep puts the old output back, or
    removes it once the new one is in place: it is marked as a temporary while aside)."""
    old = tmp.with_name(tmp.name + OLD_SUFFIX)
    with stop_signals_deferred():
        os.rename(path, old)
        if old.is_dir():
            _mark_temporary(old)
        try:
            os.rename(tmp, path)
        except OSError:
            if old.is_dir():
                _unmark(old)
            os.rename(old, path)
            raise
        os.rename(old, tmp)


def _commit_file(tmp: Path, path: Path, replace: bool, marker: bool = False) -> Undo:
    """Rename ``tmp`` to ``path`` (an existing one replaced only if ``replace`` and, with
    ``marker``, only if it still looks like a file depthloop writes: ``WRITTEN_FILES``, as
    ``check_output`` saw it); return what undoes it."""
    if replace and marker and (path.exists() or path.is_symlink()):
        looks_written, kind = WRITTEN_FILES.get(path.suffix.lower(), (None, ""))
        if path.is_symlink() or not path.is_file():
            raise file_error(
                path, "is no longer a file depthloop wrote (it changed meanwhile); kept"
            )
        if looks_written is not None and not looks_written(path):
            raise file_error(
                path, f"is no longer {kind} (it changed while this run was writing it); kept"
            )
    if replace and (path.exists() or path.is_symlink()):
        if _exchange(tmp, path):  # ``tmp`` holds the old file now: its cleanup removes it

            def exchange_back() -> None:
                _exchange(tmp, path)

            return exchange_back
        backup = tmp.with_name(tmp.name + OLD_SUFFIX)  # the old file, to put back on undo
        try:
            os.link(path, backup, follow_symlinks=False)
        except OSError:  # no hard links here either: this replace cannot be undone
            os.replace(tmp, path)
            return lambda: None
        os.replace(tmp, path)
        return lambda: os.replace(backup, path)
    if replace:
        os.replace(tmp, path)
        return lambda: os.rename(path, tmp)
    try:
        os.link(tmp, path)  # fails if ``path`` exists, in one step
    except FileExistsError:
        raise _appeared(path) from None
    except OSError:  # a file system without hard links
        if path.exists():
            raise _appeared(path) from None
        os.replace(tmp, path)
        return lambda: os.rename(path, tmp)
    return path.unlink


def _commit_all(commits: Sequence[tuple[Path, Callable[[], Undo]]]) -> None:
    """Run each commit (its output, the step) in order; if one fails, undo the ones before,
    so the outputs are all new or all as they were. No stop signal lands in between."""
    undo: list[Undo] = []
    with stop_signals_deferred():
        try:
            for path, commit in commits:
                try:
                    undo.append(commit())
                except OSError as error:
                    raise write_error(path, error) from None
        except BaseException:
            for step in reversed(undo):
                with contextlib.suppress(OSError):
                    step()
            raise


@contextlib.contextmanager
def _atomic_outputs(
    paths: Sequence[str | Path], is_dir: bool, replace: bool, marker: bool
) -> Iterator[list[Path]]:
    """Temporaries of ``paths``, committed in order on success: all of them or none."""
    outputs = [normalised(path) for path in paths]
    if is_dir:
        for path in outputs:
            check_not_protected(path)
    with contextlib.ExitStack() as stack:
        temporaries = [stack.enter_context(_temporary(path, is_dir)) for path in outputs]
        try:
            yield temporaries
            if marker and is_dir:
                for tmp in temporaries:
                    (tmp / MARKER).write_text(MARKER_TEXT)
        except OSError as error:
            converted = _write_error_inside(error, temporaries, outputs)
            if converted is not None:
                raise converted from None
            raise
        commits = [
            (
                path,
                functools.partial(_commit_dir, tmp, path, replace, marker)
                if is_dir
                else functools.partial(_commit_file, tmp, path, replace, marker),
            )
            for tmp, path in zip(temporaries, outputs, strict=True)
        ]
        _commit_all(commits)


@contextlib.contextmanager
def atomic_dirs(
    paths: Sequence[str | Path], *, replace: bool = True, marker: bool = False
) -> Iterator[list[Path]]:
    """``atomic_dir`` of several folders, committed together: a failure at any of them (one
    appeared, its folder became unwritable) leaves every one of them as it was."""
    with _atomic_outputs(paths, is_dir=True, replace=replace, marker=marker) as temporaries:
        yield temporaries


@contextlib.contextmanager
def atomic_files(
    paths: Sequence[str | Path], *, replace: bool = True, marker: bool = False
) -> Iterator[list[Path]]:
    """``atomic_file`` of several files, committed together, as ``atomic_dirs``; ``marker``
    (the depthloop command's outputs): replace only a file that still looks like one depthloop
    writes (``WRITTEN_FILES``), as a folder is replaced only while it holds ``MARKER``."""
    with _atomic_outputs(paths, is_dir=False, replace=replace, marker=marker) as temporaries:
        yield temporaries


@contextlib.contextmanager
def atomic_dir(path: str | Path, *, replace: bool = True, marker: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder; on success it becomes ``path`` in one rename.

    ``replace``: an existing ``path`` (even one that appeared during the run) is replaced;
    otherwise the run fails and leaves it. ``marker``: write ``MARKER`` into the folder and
    replace only a folder holding one (the depthloop command's outputs).
    """
    with atomic_dirs([path], replace=replace, marker=marker) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_file(path: str | Path, *, replace: bool = True, marker: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (an empty file); on success it becomes ``path``
    (``marker``: as ``atomic_files``)."""
    with atomic_files([path], replace=replace, marker=marker) as (tmp,):
        yield tmp


def _strict(value):
    """Replace NaN / inf by None so the JSON is strict (undefined metrics read as null)."""
    if isinstance(value, dict):
        return {key: _strict(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data: dict) -> None:
    """Write strict JSON atomically (sorted keys not forced: order is the reader's table)."""
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(_strict(data), indent=2, allow_nan=False) + "\n")


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically."""
    with atomic_file(path) as tmp:
        tmp.write_text(text)
