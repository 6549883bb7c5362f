"""User-facing errors: one exception type and the stage entry-point wrapper that prints it."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

EXIT_USER_ERROR = 2  # same code argparse uses for bad usage
EXIT_INCOMPLETE = 1  # the run finished, but some inputs could not be processed (listed)
SIGNAL_EXIT_BASE = 128  # a shell reports death by signal N as 128 + N: 130 for Ctrl-C, 143 TERM


class DepthloopError(Exception):
    """A problem with the user's input, files or params; the message names the file and the fix.

    The public functions raise it for input, files or options a user can fix, as
    ``<file>: <problem>; <fix>`` where a file is at fault; the command prints it as
    ``depthloop: error: ...`` and exits with ``exit_code`` (2, as argparse does for bad usage;
    an incomplete run: 1).

    Example:
        >>> import tempfile
        >>> import depthloop
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     try:
        ...         depthloop.read_disparity(f"{tmp}/missing_disparity.png")
        ...     except depthloop.DepthloopError as error:
        ...         print(str(error).replace(tmp, "TMP"), error.exit_code)
        TMP/missing_disparity.png: missing; check the path, or restore the file 2
    """

    exit_code = EXIT_USER_ERROR


class FrameProblem(DepthloopError):
    """What is wrong with one frame's content; whoever reads the frame names its file."""


class Incomplete(DepthloopError):
    """The run wrote what it could; the message lists the inputs it skipped and why."""

    exit_code = EXIT_INCOMPLETE


class Interrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived: unwinds like KeyboardInterrupt, so temporaries go."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def file_error(path: str | Path, problem: str) -> DepthloopError:
    """Build the error for one file: ``<path>: <problem>``."""
    return DepthloopError(f"{path}: {problem}")


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # Ctrl-C, kill, a closed terminal


def _interrupt(signum: int, _frame) -> None:
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)  # a second Ctrl-C must not cut the cleanup short
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_signals_deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block is done, then act on the first one.

    For steps that must not be cut in two (the renames of a commit). Python runs its handlers
    in the main thread whichever thread the kernel delivers to, so the handlers themselves are
    swapped (a signal mask would not hold with other threads about); off the main thread, the
    block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda signum, _frame: pending.append(signum))
        for sig in STOP_SIGNALS
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if pending:
            signal.raise_signal(pending[0])


def run_stage(name: str, main: Callable[[], None]) -> None:
    """Run a stage's ``main``; a DepthloopError prints ``<name>: error: ...`` and exits 2
    (an ``Incomplete`` run: 1).

    SIGINT, SIGTERM and SIGHUP stop it with one line and exit 130 / 143 / 129, after every
    unfinished output's temporaries are removed (each ``atomic_dir`` / ``atomic_file`` unwinds).
    """
    for stream in (sys.stdout, sys.stderr):
        # a file name that is not UTF-8 prints escaped instead of crashing the message
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.signal(sig, _interrupt) for sig in STOP_SIGNALS} if main_thread else {}
    try:
        main()
    except DepthloopError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        raise SystemExit(error.exit_code) from None
    except Interrupted as interrupt:
        print(
            f"{name}: interrupted by {interrupt}; unfinished outputs were removed",
            file=sys.stderr,
        )
        raise SystemExit(SIGNAL_EXIT_BASE + interrupt.signum) from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
