"""The temporaries of atomic outputs: their names, their locks and proofs, and the sweep.

Every temporary ``.tmp-NAME.XXXXXXXX`` has a lock file beside it (the same name + ``.lock``)
that its writer holds with ``fcntl.flock`` for as long as it lives, and a temporary folder holds
``TMP_MARKER`` from its creation until its commit. A name is no proof: the lock and the marker
hold ``temporary_proof`` of their own entry (``TMP_TOKEN`` and the entry's name), which only
this module writes. A later write of the same output sweeps only what provably is an abandoned
temporary (``may_sweep``): beside a free lock holding its proof (its writer was killed: SIGKILL
skips cleanup), a regular file, or a real folder holding its proof or nothing at all (a writer
killed between the folder and its marker); without such a lock, only a real folder holding its
proof. Nothing is read or removed through a symbolic link. A concurrent run's live temporary,
and a user's own ``.tmp-...`` file, folder or lock, are never touched. A run killed between the
two renames of a commit left the old output beside its temporary: ``remove_stale`` puts it back.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import shutil
import stat
import tempfile
from pathlib import Path

TMP_PREFIX = ".tmp-"
TMP_RANDOM = "?" * 8  # the random part tempfile.mkstemp puts in a name
LOCK_SUFFIX = ".lock"  # beside each temporary; held by its writer while it is alive
OLD_SUFFIX = ".old"  # the output being replaced, between the two renames of a commit
# in every temporary folder from its creation until its commit: what proves a lock-less
# ``.tmp-...`` folder is depthloop's own (a user's folder of that name never holds it)
TMP_MARKER = ".depthloop-temporary"
# what a temporary's lock and its folder's marker hold, before the entry's own name: a user's
# look-alike holds something else (or is empty), so the sweep leaves it
TMP_TOKEN = "depthloop-temporary 7c2f4e9a-unfinished-output-removed-by-its-next-write"


def remove_entry(path: Path) -> None:
    """Remove a temporary (folder, file or link), if it is there."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def temporaries_glob(path: Path, is_dir: bool) -> str:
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
        remove_entry(entry)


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


def remove_stale(path: Path, is_dir: bool) -> None:
    """Delete the abandoned temporaries of ``path`` (``may_sweep``); a live writer's stay."""
    pattern = temporaries_glob(path, is_dir)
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


def locked_name(path: Path, is_dir: bool) -> tuple[int, Path]:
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


def mark_temporary(folder: Path) -> None:
    """Write ``TMP_MARKER`` (its proof) into ``folder``: from now on the sweep may remove it."""
    with contextlib.suppress(OSError):  # an unwritable folder is left for its owner
        (folder / TMP_MARKER).write_bytes(temporary_proof(folder.name))


def unmark(folder: Path) -> None:
    (folder / TMP_MARKER).unlink(missing_ok=True)
