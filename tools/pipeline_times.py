"""Time every stage of ``dvc repro``: run it, stamp each stage's start and end, print a table.

A stage's time runs from DVC's ``Running stage 'NAME'`` line to the next stage's line (or the
end of the run), so it holds DVC's own work for the stage too (hashing and caching its outputs);
a stage DVC skips takes no time and is listed as skipped. ``--out`` writes the table as JSON
(``metrics/pipeline_times.json``: the README's first-run time comes from it).

    python -m tools.pipeline_times [--out metrics/pipeline_times.json] [-- dvc repro args]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path

RUNNING = re.compile(r"^Running stage '([^']+)'")
SKIPPED = re.compile(r"^Stage '([^']+)' didn't change, skipping")


def stage_times(lines: Iterable[tuple[float, str]], end: float) -> tuple[dict, list[str]]:
    """(stage -> seconds, skipped stages) of ``dvc repro``'s (time, line) pairs, in run order."""
    times: dict[str, float] = {}
    skipped: list[str] = []
    current, started = None, 0.0
    for stamp, line in lines:
        if match := RUNNING.match(line):
            if current is not None:
                times[current] = stamp - started
            current, started = match.group(1), stamp
        elif match := SKIPPED.match(line):
            skipped.append(match.group(1))
    if current is not None:
        times[current] = end - started
    return times, skipped


def run_repro(arguments: list[str]) -> tuple[dict, list[str], float, int]:
    """Run ``dvc repro ARGUMENTS``, echoing its output; (times, skipped, total s, exit code)."""
    start = time.monotonic()
    process = subprocess.Popen(
        ["dvc", "repro", *arguments],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        errors="replace",
    )
    assert process.stdout is not None  # asked for with stdout=PIPE
    stamped = []
    for line in process.stdout:
        sys.stdout.write(line)
        # progress bars redraw with carriage returns: the last state is the line
        stamped.append((time.monotonic() - start, line.rsplit("\r", 1)[-1].strip()))
    code = process.wait()
    total = time.monotonic() - start
    times, skipped = stage_times(stamped, total)
    return times, skipped, total, code


def format_table(times: dict, skipped: list[str], total: float) -> str:
    rows = [f"{'stage':<28} {'s':>8} {'share':>6}"]
    for name, seconds in sorted(times.items(), key=lambda item: -item[1]):
        rows.append(f"{name:<28} {seconds:8.1f} {seconds / max(total, 1e-9):6.1%}")
    rows.append(f"{'dvc repro, in all':<28} {total:8.1f}")
    if skipped:
        rows.append(f"skipped (unchanged): {', '.join(skipped)}")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="write the table as JSON here")
    parser.add_argument("repro_args", nargs="*", help="passed to dvc repro (after --)")
    args = parser.parse_args()
    times, skipped, total, code = run_repro(args.repro_args)
    print(format_table(times, skipped, total))
    if args.out is not None:
        report = {
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "load_average_at_end": os.getloadavg()[0],
            "total_s": round(total, 1),
            "stages_s": {name: round(seconds, 1) for name, seconds in times.items()},
            "skipped": skipped,
            "exit_code": code,
        }
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    sys.exit(code)


if __name__ == "__main__":
    main()
