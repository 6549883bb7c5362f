"""Run the README's two commands in a fresh clone, as a new user would, and time each step.

The commands are read from the README's first code block (its two lines), split at ``&&`` and
run step by step in one shell, in a clone of the repository at HEAD with a new venv; the
``dvc repro`` step runs under ``tools.pipeline_times`` (``--force`` with ``--every-stage``:
every stage runs, as on a machine whose models differ from ``dvc.lock``'s). The clone's
``dvc.lock`` and metrics are the run's results; ``--out`` writes the times as JSON
(``metrics/fresh_clone.json``: the README's times come from it). ``--commands first`` runs the
first command only, ``second`` the second only, its times added to those ``--out`` holds.

    python -m tools.fresh_clone --work /tmp/fresh [--every-stage] [--out metrics/fresh_clone.json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTEST_SUMMARY = re.compile(r"(\d+) passed(?:, (\d+) \w+)*.* in ([\d.]+)s")


def readme_commands(readme: Path = ROOT / "README.md") -> list[list[str]]:
    """The steps (split at ``&&``) of each line of the README's first code block."""
    block = readme.read_text().split("```bash\n", 1)[1].split("```", 1)[0]
    return [[step.strip() for step in line.split("&&")] for line in block.strip().splitlines()]


def timed_step(step: str, every_stage: bool) -> str:
    """The shell text of one step: ``dvc repro`` under ``tools.pipeline_times``."""
    if step == "dvc repro":
        force = " -- --force" if every_stage else ""
        return f"python -m tools.pipeline_times --out metrics/pipeline_times.json{force}"
    return step


def run_steps(clone: Path, steps: list[str], every_stage: bool, log: Path) -> list[dict]:
    """Run ``steps`` in one bash in ``clone``, stamping each; (step, seconds, exit) each."""
    stamp = 'echo "@@step $? $(date +%s.%N)"'
    script = ["set -o pipefail", f"cd {shlex.quote(str(clone))}", stamp]
    for step in steps:
        script += [f"{timed_step(step, every_stage)} || exit $?", stamp]
    with log.open("a") as out:
        result = subprocess.run(
            ["bash", "-c", "\n".join(script)], stdout=subprocess.PIPE, stderr=out, text=True
        )
        out.write(result.stdout)
    stamps = [
        float(line.split()[2]) for line in result.stdout.splitlines() if line.startswith("@@step")
    ]
    rows = [
        {"step": step, "s": round(end - start, 1)}
        for step, start, end in zip(steps, stamps, stamps[1:], strict=False)
    ]
    if result.returncode != 0:
        raise SystemExit(f"fresh_clone: {steps[len(rows) - 1]!r} failed; see {log}")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, required=True, help="an empty folder for the clone")
    parser.add_argument("--out", type=Path, help="write the times as JSON here")
    parser.add_argument("--every-stage", action="store_true", help="dvc repro --force")
    parser.add_argument("--commands", choices=("both", "first", "second"), default="both")
    args = parser.parse_args()
    clone, log = args.work / "clone", args.work / "fresh_clone.log"
    args.work.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "clone", "-q", "--no-local", str(ROOT), str(clone)], check=True)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True, text=True
    ).stdout.strip()
    load = os.getloadavg()[0]
    first, second = readme_commands()
    report: dict = {}
    if args.commands == "second" and args.out is not None and args.out.is_file():
        report = json.loads(args.out.read_text())  # the first command's run, kept
    if args.commands != "second":
        started = time.monotonic()
        report |= {"commit": commit, "cores": os.cpu_count(), "load_average_at_start": load}
        report["first_command"] = run_steps(clone, first, args.every_stage, log)
        report["first_command_s"] = round(time.monotonic() - started, 1)
        report["every_stage"] = args.every_stage
    if args.commands != "first":
        report["second_command_commit"] = commit
        started = time.monotonic()
        report["second_command"] = run_steps(clone, second, False, log)
        report["second_command_s"] = round(time.monotonic() - started, 1)
        summary = PYTEST_SUMMARY.findall(log.read_text())
        if summary:
            report["tests_passed"] = int(summary[-1][0])
            report["pytest_s"] = float(summary[-1][2])
    text = json.dumps(report, indent=2) + "\n"
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
