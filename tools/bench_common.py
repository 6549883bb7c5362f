"""What every benchmark of ``tools/`` shares: a timed row, the round-robin measure, the load
line and the run's header, and the table of rows.

    from tools.bench_common import Row, measure, format_rows
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from depthloop.evaluation.timing import WARMUP_RUNS

RUNS = 20  # timed calls per row; the median is reported
TORCH_THREADS = 2  # the 2-core budget the speed targets are set for
ORT_THREADS = 2


@dataclass
class Row:
    """One table row: batch size -> a call that processes that many frames."""

    method: str
    backend: str
    calls: dict[int, Callable[[], object]]
    target_ms: float | None = None
    params: int | None = None
    ms_per_frame: dict[int, float] = field(default_factory=dict)  # median, set by ``measure``
    min_ms_per_frame: dict[int, float] = field(default_factory=dict)  # fastest run

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "backend": self.backend,
            "params": self.params,
            "ms_per_frame": {f"batch_{b}": ms for b, ms in self.ms_per_frame.items()},
            "min_ms_per_frame": {f"batch_{b}": ms for b, ms in self.min_ms_per_frame.items()},
            "target_ms": self.target_ms,
        }


def measure(rows: list[Row], runs: int) -> None:
    """Set each row's median (and fastest) ms per frame over ``runs`` calls per batch size,
    after warm-up.

    The calls go round-robin over all rows, so load from other processes on shared cores
    slows every row alike instead of whichever row happened to run at the time; the fastest
    run is what the row costs when it had the cores to itself.
    """
    cases = [(row, batch, call) for row in rows for batch, call in row.calls.items()]
    for _, _, call in cases:
        for _ in range(WARMUP_RUNS):
            call()
    times: list[list[float]] = [[] for _ in cases]
    for _ in range(runs):
        for case_times, (_, _, call) in zip(times, cases, strict=True):
            start = time.perf_counter()
            call()
            case_times.append((time.perf_counter() - start) * 1000.0)
    for case_times, (row, batch, _) in zip(times, cases, strict=True):
        row.ms_per_frame[batch] = statistics.median(case_times) / batch
        row.min_ms_per_frame[batch] = min(case_times) / batch


def load_average() -> str:
    """The 1-minute load average over the CPU count: above 1 means others shared the cores."""
    return f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"


def header(runs: int, size: tuple[int, int]) -> str:
    """The run's setup line: size, torch and ONNX Runtime threads, runs, machine and load."""
    import onnxruntime as ort
    import torch

    return (
        f"{size[0]}x{size[1]}, torch {torch.__version__} with {torch.get_num_threads()} threads, "
        f"onnxruntime {ort.__version__} with {ORT_THREADS} intra-op threads, "
        f"median of {runs} runs after warm-up, {platform.machine()} at start {load_average()}; "
        "random weights (speed does not depend on them); the machine may be shared, so compare "
        "rows of one run only"
    )


def format_rows(rows: list[Row], batches: tuple[int, ...] = (1,)) -> str:
    """Median ms per frame (fastest run in brackets) per batch size, and the target if any."""
    lines = [
        f"{'method':<48} {'backend':<20} {'params':>9} "
        + " ".join(f"{f'batch {b} ms (min)':>18}" for b in batches)
        + f" {'target':>10}"
    ]
    for row in rows:
        times = " ".join(
            f"{f'{row.ms_per_frame[b]:.1f} ({row.min_ms_per_frame[b]:.1f})':>18}"
            if b in row.ms_per_frame
            else f"{'-':>18}"
            for b in batches
        )
        params = f"{row.params:>9,}" if row.params is not None else f"{'-':>9}"
        target = "-" if row.target_ms is None else f"<={row.target_ms:g}"
        if row.target_ms is not None:
            met = [b for b, ms in row.ms_per_frame.items() if ms <= row.target_ms]
            target += " ok" if 1 in met else f" b{met[0]} ok" if met else " MISS"
        lines.append(f"{row.method:<48} {row.backend:<20} {params} {times} {target:>10}")
    return "\n".join(lines)


def add_size_argument(
    parser: argparse.ArgumentParser, default: tuple[int, int], flag: str = "--size", what=""
) -> None:
    """``flag WIDTH HEIGHT``: the frame size a benchmark runs at (``default``)."""
    parser.add_argument(
        flag,
        type=int,
        nargs=2,
        default=default,
        metavar=("WIDTH", "HEIGHT"),
        help=f"{what or 'frame size'} (default {default[0]} {default[1]}; smaller for a quick "
        "check)",
    )
