"""Overlap reading and writing frames with the work between: a prefetching reader and a
bounded background writer, one thread each (PNG decoding and encoding release the GIL).

At most ``depth`` frames are read ahead and ``depth`` writes are pending, so memory stays
bounded on a tree of any size; results come in the order of the inputs.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

Item = TypeVar("Item")
Loaded = TypeVar("Loaded")
DEPTH = 2  # frames read ahead / writes pending


def prefetched(
    items: Iterable[Item],
    load: Callable[[Item], Any],
    depth: int = DEPTH,
    then: Callable[[Any], Loaded] | None = None,
) -> Generator[tuple[Item, Future[Loaded]], None, None]:
    """Yield ``(item, future of load(item))`` in order while the next ``depth`` items load in
    a background thread; ``future.result()`` gives the value or raises the load's error.

    With ``then``, the future is of ``then(load(item))``, ``then`` running in a second thread:
    an item goes through ``then`` while the next one loads (a filler's ``start`` beside the
    reading of the next frame's PNGs), and an error of either stage is raised by its item's
    future.
    """
    with (
        ThreadPoolExecutor(1, thread_name_prefix="read") as pool,
        ThreadPoolExecutor(1, thread_name_prefix="prepare") as second,
    ):
        pending: deque[tuple[Item, Future[Loaded]]] = deque()
        loads: deque[Future[Any]] = deque(maxlen=depth + 1)  # the loads that may not have run

        def submit(item: Item) -> Future[Loaded]:
            loaded = pool.submit(load, item)
            if then is None:
                return loaded
            loads.append(loaded)
            stage = then  # bound for the lambda, which runs in the second thread later
            return second.submit(lambda: stage(loaded.result()))

        try:
            for item in items:
                pending.append((item, submit(item)))
                if len(pending) > depth:
                    yield pending.popleft()
            while pending:
                yield pending.popleft()
        finally:
            for future in (*loads, *(future for _, future in pending)):
                future.cancel()


class BackgroundWriter:
    """``submit(fn, *args)`` runs ``fn`` in a writer thread, at most ``depth`` pending;
    ``close()`` or leaving the ``with`` block waits for every write and raises the first
    write's error. On an error
    inside the block the pending writes are cancelled or waited for, so nothing writes after
    the block (an atomic output folder can then be removed safely)."""

    def __init__(self, depth: int = DEPTH) -> None:
        self.depth = depth
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="write")
        self._pending: deque[Future[Any]] = deque()

    def submit(self, fn: Callable[..., Any], *args: Any) -> None:
        while len(self._pending) >= self.depth:
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(fn, *args))

    def close(self) -> None:
        """Wait for every pending write; raise the first one's error."""
        while self._pending:
            self._pending.popleft().result()

    def __enter__(self) -> BackgroundWriter:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if error is not None:
            for future in self._pending:
                future.cancel()
        try:
            while self._pending:
                future = self._pending.popleft()
                if error is None:
                    future.result()
                elif not future.cancelled():
                    future.exception()  # wait; the block's own error is the one raised
        finally:
            self._pool.shutdown(wait=True)
