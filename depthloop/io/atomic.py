"""Atomic outputs: a folder or file appears complete or not at all.

An output is written into a locked temporary beside it (``depthloop.io.temporaries``), then
committed. ``atomic_dirs`` / ``atomic_files`` commit several outputs (a fill and its confidence)
both or neither: each commit can be undone, and a failed later one undoes the earlier ones. The
commit checks again what ``depthloop.io.guards`` checked before the work: the output is still
not protected, and a replaced one is still one depthloop wrote.

A replaced folder is swapped with its new version in one ``renameat2(RENAME_EXCHANGE)`` where
the OS has one; elsewhere the two renames run with the stop signals deferred, and a run killed
between them leaves the old output beside its temporary, which the next run puts back.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import json
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from depthloop.errors import DepthloopError, file_error, stop_signals_deferred
from depthloop.io.guards import MARKER, WRITTEN_FILES, check_not_protected, holds_marker, normalised
from depthloop.io.temporaries import (
    LOCK_SUFFIX,
    OLD_SUFFIX,
    TMP_MARKER,
    locked_name,
    mark_temporary,
    remove_entry,
    remove_stale,
    temporary_proof,
    unmark,
)

MARKER_TEXT = "written by the depthloop command; its --overwrite may replace this folder\n"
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
        remove_stale(path, is_dir)
        fd, tmp = locked_name(path, is_dir)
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
        remove_entry(tmp)
        remove_entry(tmp.with_name(tmp.name + OLD_SUFFIX))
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
    unmark(tmp)  # the committed folder is the output, not a temporary
    if path.exists() or path.is_symlink():
        if not replace:
            raise _appeared(path)
        check_not_protected(path)
        if marker and not holds_marker(path):
            raise file_error(path, f"is no longer a folder depthloop wrote (no {MARKER}); kept")
        _swap(tmp, path)
        mark_temporary(tmp)  # it holds the old output now: the temporary's cleanup removes it

        def swap_back() -> None:
            unmark(tmp)
            _swap(tmp, path)
            mark_temporary(tmp)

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
            mark_temporary(old)
        try:
            os.rename(tmp, path)
        except OSError:
            if old.is_dir():
                unmark(old)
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
