"""The ``depthloop`` command's arguments, checked once for the command and the Python API alike.

``fill_tree``, ``predict_tree`` and ``export_checkpoint`` check every argument they share with
the command here, and raise ``DepthloopError`` with the very message the command prints for
the same value (``argument --FLAG: ...``, as argparse words its own); the command's argument
types call the same checks (``parse_positive_integer``, ``parse_positive_number``).

    >>> positive_integer(3)
    3
    >>> checked("--width", positive_integer, 1.5)
    Traceback (most recent call last):
    ...
    depthloop.errors.DepthloopError: argument --width: must be a positive integer, got 1.5
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar

from depthloop.device import DEVICES as DEVICES  # the command's --device choices
from depthloop.errors import DepthloopError

RESIZE_MODES = ("nearest", "linear")

T = TypeVar("T")


def positive_integer(value: object) -> int:
    """``value`` if it is an int >= 1 (not a bool); else ValueError saying what it is."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        return value
    raise ValueError(f"must be a positive integer, got {value!r}")


def parse_positive_integer(text: str) -> int:
    """A command-line positive integer: ``positive_integer`` of the text read as an int."""
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"must be a positive integer, got {text!r}") from None
    return positive_integer(value)


def positive_number(value: object) -> float:
    """``value`` as a float if it is a finite number > 0 (an int or a float, not a bool or a
    string); else ValueError saying what it is."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"must be a number, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"must be a positive number, got {value!r}")
    return float(value)


def parse_positive_number(text: str) -> float:
    """A command-line positive number: ``positive_number`` of the text read as a float."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"must be a number, got {text!r}") from None
    return positive_number(value)


def checked(flag: str, check: Callable[[object], T], value: object) -> T:
    """``check(value)``, its ValueError as the command's message for ``flag``."""
    try:
        return check(value)
    except ValueError as error:
        raise DepthloopError(f"argument {flag}: {error}") from None


def check_choice(flag: str, value: object, choices: Sequence[str]) -> None:
    """Refuse a ``value`` of ``flag`` that is not one of ``choices``, as argparse words it."""
    if not (isinstance(value, str) and value in choices):
        listed = ", ".join(map(repr, choices))
        raise DepthloopError(f"argument {flag}: invalid choice: {value!r} (choose from {listed})")


def check_splits(splits: object) -> None:
    """Refuse ``splits`` unless None or a list (or tuple) of split names."""
    if splits is None:
        return
    if isinstance(splits, str) or not isinstance(splits, list | tuple):
        raise DepthloopError(
            f"argument --splits: give a list of split names, e.g. ['test'], not {splits!r}"
        )
    for split in splits:
        if not (isinstance(split, str) and split):
            raise DepthloopError(f"argument --splits: a split is a folder name, got {split!r}")
