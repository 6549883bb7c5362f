"""User-facing errors: one exception type and the stage entry-point wrapper that prints it."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

EXIT_USER_ERROR = 2  # same code argparse uses for bad usage


class DepthloopError(Exception):
    """A problem with the user's input, files or params; the message names the file and the fix."""


def file_error(path: str | Path, problem: str) -> DepthloopError:
    """Build the error for one file: ``<path>: <problem>``."""
    return DepthloopError(f"{path}: {problem}")


def run_stage(name: str, main: Callable[[], None]) -> None:
    """Run a stage's ``main``; a DepthloopError prints ``<name>: error: ...`` and exits 2."""
    try:
        main()
    except DepthloopError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        raise SystemExit(EXIT_USER_ERROR) from None
