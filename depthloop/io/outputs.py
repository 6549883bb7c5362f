"""Atomic outputs: a stage's folder or file appears complete, or not at all."""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

TMP_PREFIX = ".tmp-"
TMP_RANDOM = "?" * 8  # the random part tempfile.mkdtemp / mkstemp put in a name


def _remove_stale(path: Path, pattern: str, is_dir: bool) -> None:
    """Delete temporaries of ``path`` that a killed run left behind (SIGKILL skips cleanup)."""
    for stale in path.parent.glob(pattern):
        if is_dir and stale.is_dir():
            shutil.rmtree(stale)
        elif not is_dir and stale.is_file():
            stale.unlink()


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling folder; on success it replaces ``path`` in one rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path, f"{TMP_PREFIX}{glob.escape(path.name)}.{TMP_RANDOM}", is_dir=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{path.name}.", dir=path.parent))
    try:
        yield tmp
        if path.exists():
            shutil.rmtree(path)
        os.rename(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stem, suffix = glob.escape(path.stem), glob.escape(path.suffix)
    _remove_stale(path, f"{TMP_PREFIX}{stem}.{TMP_RANDOM}{suffix}", is_dir=False)
    fd, name = tempfile.mkstemp(
        prefix=f"{TMP_PREFIX}{path.stem}.", suffix=path.suffix, dir=path.parent
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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
