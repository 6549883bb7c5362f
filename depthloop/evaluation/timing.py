"""Wall-clock timing of a per-frame function, as every ms/frame metric is measured."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

WARMUP_RUNS = 3  # untimed calls before timing: first calls allocate and pick kernels


def median_ms(fn: Callable, inputs: list, runs_per_input: int = 1) -> float:
    """Median wall time of ``fn(*input)`` over the inputs, in ms, after WARMUP_RUNS calls."""
    for _ in range(WARMUP_RUNS):
        fn(*inputs[0])
    times = []
    for args in inputs:
        for _ in range(runs_per_input):
            start = time.perf_counter()
            fn(*args)
            times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)
