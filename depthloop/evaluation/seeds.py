"""Table 2 over seeds: mean and spread of the metrics of DVC experiments run with other seeds.

The runs are DVC's own experiments of the current commit (``dvc exp run --queue -S
train.seed=N ...``, ``dvc queue start``), each a commit under ``refs/exps/`` holding its
metrics files and params; the commit itself is one more run. For each k: mean and standard
deviation of Eq. 3, Eq. 4, ``measured_accuracy``, ``hole_mae_px`` and AbsRel; for each step
k -> k+1 the mean change paired by seed and whether it is within noise (``|mean| <= 2 sd /
sqrt(n)``); the same for the learned rows of ``evaluate``.

    python -m depthloop.evaluation.seeds --out metrics/seeds.json --markdown metrics/seeds.md
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import yaml

from depthloop.errors import DepthloopError, file_error, run_stage
from depthloop.evaluation.report import markdown
from depthloop.io.atomic import write_json, write_text
from depthloop.io.guards import check_stage_outputs

LOOP_METRICS = ("accuracy", "corrected_pixels", "measured_accuracy", "hole_mae_px", "absrel")
# the paper's completion, the guided fillers and the classical fills they are measured against
METHOD_ROWS = ("completion", "guided_gt", "guided_self", "weighted_median", "nearest")
METHOD_METRICS = ("hole_mae_px", "hole_mae_top50_px", "ause_px")
NOISE_SEMS = 2.0  # a change within 2 standard errors of 0 is noise
SEED_KEYS = ("train.seed", "completion.seed", "guided.seed")
MARKDOWN_HEAD = b"Table 2 over"  # how the --markdown file starts: an existing one is replaced


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout
    except subprocess.CalledProcessError as error:
        raise DepthloopError(f"git {' '.join(args)}: {error.stderr.strip()}") from None


def runs(revision: str = "HEAD") -> dict[str, str]:
    """Name -> commit of every run: ``revision`` itself and its DVC experiments."""
    head = _git("rev-parse", revision).strip()
    prefix = f"refs/exps/{head[:2]}/{head[2:]}/"
    found = {"HEAD": head}
    for line in _git("for-each-ref", "--format=%(objectname) %(refname)", prefix).splitlines():
        commit, ref = line.split()
        found[ref[len(prefix) :]] = commit
    return found


def _read(commit: str, path: str) -> dict:
    text = _git("show", f"{commit}:{path}")
    return yaml.safe_load(text) if path.endswith(".yaml") else json.loads(text)


def _iteration(commit: str, k: int) -> dict:
    """Iteration k's scores at ``commit``: its scores file, or at a commit from before Table 2's
    rows and the scores were two files, the one file it had."""
    try:
        return _read(commit, f"metrics/scores/iter_{k}.json")
    except DepthloopError:
        return _read(commit, f"metrics/iter_{k}.json")


def seeds_of(params: dict) -> tuple[int, ...]:
    """The run's seeds, in SEED_KEYS order."""
    return tuple(params[key.split(".")[0]][key.split(".")[1]] for key in SEED_KEYS)


def spread(values: list[float | None]) -> dict[str, float]:
    """Mean, sample standard deviation and count of finite values (``None``: a run without it)."""
    array = np.array([v for v in values if v is not None and math.isfinite(v)], np.float64)
    sd = float(array.std(ddof=1)) if array.size > 1 else float("nan")
    return {"mean": float(array.mean()) if array.size else float("nan"), "sd": sd, "n": array.size}


def step(before: list[float | None], after: list[float | None]) -> dict[str, float]:
    """The change after - before paired by run, and whether it is within noise."""
    pairs = zip(before, after, strict=True)
    stats = spread([b - a for a, b in pairs if a is not None and b is not None])
    sem = stats["sd"] / math.sqrt(stats["n"]) if stats["n"] > 1 else float("nan")
    return stats | {"within_noise": bool(not abs(stats["mean"]) > NOISE_SEMS * sem)}


def summarise_runs(found: dict[str, str]) -> dict:
    """metrics/seeds.json: per-k and per-step statistics over the runs, and their seeds."""
    params = {name: _read(commit, "params.yaml") for name, commit in found.items()}
    ks = [int(k) for k in params["HEAD"]["loop"]["iterations"]]
    loop = {k: {name: _iteration(commit, k) for name, commit in found.items()} for k in ks}
    evaluate = {name: _read(commit, "metrics/evaluate.json") for name, commit in found.items()}
    names = list(found)
    table = {
        str(k): {m: spread([loop[k][n].get(m) for n in names]) for m in LOOP_METRICS} for k in ks
    }
    steps = {
        f"{k}->{k + 1}": {
            m: step([loop[k][n].get(m) for n in names], [loop[k + 1][n].get(m) for n in names])
            for m in LOOP_METRICS
        }
        for k in ks[:-1]
    }
    methods = {
        row: {m: spread([evaluate[n].get(row, {}).get(m) for n in names]) for m in METHOD_METRICS}
        for row in METHOD_ROWS
        if all(row in evaluate[n] for n in names)
    }
    return {
        "runs": {name: {"commit": found[name], "seeds": seeds_of(params[name])} for name in names},
        "seed_keys": list(SEED_KEYS),
        "loop": table,
        "steps": steps,
        "methods": methods,
    }


def _cell(stats: dict, noise: bool = False) -> str:
    if stats["n"] == 0:
        return "-"
    marked = noise and stats.get("within_noise")
    return f"{stats['mean']:.2f} ± {stats['sd']:.2f}" + (" (noise)" if marked else "")


def seeds_markdown(summary: dict) -> str:
    """Table 2 as mean ± sd, the paired steps, and the learned rows."""
    seeds = ", ".join(str(run["seeds"]) for run in summary["runs"].values())
    loop = [[k, *[_cell(row[m]) for m in LOOP_METRICS]] for k, row in summary["loop"].items()]
    steps = [
        [name, *[_cell(row[m], noise=True) for m in LOOP_METRICS]]
        for name, row in summary["steps"].items()
    ]
    methods = [
        [name, *[_cell(row[m]) for m in METHOD_METRICS]] for name, row in summary["methods"].items()
    ]
    return "\n".join(
        [
            f"{MARKDOWN_HEAD.decode()} {len(summary['runs'])} runs (seeds {seeds}; mean ± sd):",
            "",
            markdown(["k", *LOOP_METRICS], loop),
            "",
            "Change per step, paired by run (noise: within 2 standard errors of 0):",
            "",
            markdown(["step", *LOOP_METRICS], steps),
            "",
            "Rows of evaluate (test split):",
            "",
            markdown(["method", *METHOD_METRICS], methods),
            "",
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("metrics/seeds.json"))
    parser.add_argument("--markdown", type=Path, default=Path("metrics/seeds.md"))
    parser.add_argument("--rev", default="HEAD", help="the commit whose experiments to read")
    args = parser.parse_args()
    check_stage_outputs([], files=[(args.out, ".json"), (args.markdown, ".md")])
    if args.markdown.is_file() and not args.markdown.read_bytes().startswith(MARKDOWN_HEAD):
        raise file_error(
            args.markdown,
            f"does not start with {MARKDOWN_HEAD.decode()!r}, so seeds did not write it and does "
            "not replace it; move it, or give another --markdown",
        )
    summary = summarise_runs(runs(args.rev))
    if len(summary["runs"]) < 2:
        raise DepthloopError(
            f"{args.rev}: no DVC experiments to compare; queue some first "
            "(dvc exp run --queue -S train.seed=1 ...; dvc queue start)"
        )
    write_json(args.out, summary)
    text = seeds_markdown(summary)
    write_text(args.markdown, text)
    print(text)


if __name__ == "__main__":
    run_stage("seeds", main)
