"""What the DVC stages and the other entry points (seeds, the speed bench) may write: each
refuses, before any work, an output that is, holds or lies inside one of its inputs or another of
its outputs, is the working folder, a user's folder or a file it did not write, and leaves the
user's folder as it was; a stage replaces its own earlier output (recognised without a marker).
Each stage runs in a process forked from a forkserver that imported the stages once.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

from depthloop.io.guards import MARKER
from tests.helpers import (
    CASE_TIMEOUT_S,
    INPUT,
    ROOT,
    SUBPROCESS_TIMEOUT_S,
    ForkedRun,
    flags,
    forkserver,
    prepare_options,
    snapshot,
    stage_case,
    stage_project,
    tree,
)

FORKSERVER = forkserver(["depthloop.cli", "stages.prepare", "tests.helpers"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ---------------------------------------------------------------------------------- prepare


PREPARE_CASES = {
    # its own input: exit 0 with the input gone, before
    "prepared is the input": ("prepared", lambda w: tree(w), INPUT),
    # the input's parent: exit 2 'nothing was written' with the input and notes deleted, before
    "gen0 holds the input": ("gen0", lambda w: w, INPUT),
    "panels is a user's folder": ("panels", lambda w: w / "results", "which this stage does not"),
    "gen0 is the prepared output": ("gen0", lambda w: w / "out" / "prepared", "inside the output"),
    "metrics is a text file": ("metrics", lambda w: w / "notes.txt", "give a path ending .json"),
}


@pytest.mark.parametrize("case", PREPARE_CASES)
def test_prepare_refuses_outputs_over_its_inputs_and_foreign_folders(work, tmp_path, case):
    option, where, problem = PREPARE_CASES[case]
    path = where(work)
    options = prepare_options(work, **{option: path})
    stage_case(work, tmp_path, "prepare", options, path, problem)
    assert not (work / "out").exists()  # no output of the others was left behind


def test_prepare_refuses_the_working_folder_as_an_output(work, tmp_path):
    options = prepare_options(work, panels=Path("."))
    stage_case(work, tmp_path, "prepare", options, Path("."), "the working folder")


def test_prepare_replaces_its_own_outputs(work, tmp_path):
    """The guard recognises a stage's own earlier output without a marker in it (its DVC hash
    stays that of its data): a second run replaces it."""
    project = stage_project(work, tmp_path)
    options = prepare_options(work)
    first = Run(flags(options), project, tmp_path / "logs", stage="prepare")
    assert first.wait() == 0, first.output
    written = snapshot(work / "out")
    assert not any(MARKER in name for name in written)
    again = Run(flags(options), project, tmp_path / "logs", stage="prepare")
    assert again.wait() == 0, again.output
    assert snapshot(work / "out") == written


# ------------------------------------------------------------------------ every other stage


def other_stage_options(work: Path) -> dict:
    """Every other stage with one output on one of its inputs (or on a user's folder)."""
    cs, models = tree(work), work / "models"
    new = work / "new"
    return {
        "predict": (
            {"k": 1, "model": models / "unet.pt", "prepared": cs, "out": cs / "disparity"},
            "out",
            INPUT,
        ),
        "fill": (
            {
                "k": 1,
                "gen0": cs,
                "prediction": new / "pred",
                "target": new / "gen",
                "prepared": new / "prepared",
                "out": new / "out",
                "metrics": new / "m.json",
                "scores": new / "s.json",
                "panels": cs / "leftImg8bit",
            },
            "panels",
            INPUT,
        ),
        "train": (
            {
                "k": 1,
                "prepared": cs,
                "target": new / "gen0",
                "model": cs / "unet_1.pt",
                "log": new / "log.tsv",
            },
            "model",
            INPUT,
        ),
        "train_completion": (
            {
                "prepared": new / "prepared",
                "gen0": new / "gen0",
                "target": new / "gen",
                "loop-model": models / "unet.pt",
                "model": models / "unet.pt",
                "log": new / "log.tsv",
                "metrics": new / "m.json",
                "scores": new / "s.json",
            },
            "model",
            INPUT,
        ),
        "train_guided": (
            {
                "name": "gt",
                "prepared": new / "prepared",
                "gen0": new / "gen0",
                "model": new / "m.pt",
                "log": new / "m.pt",
            },
            "model",
            "inside the output",
        ),
        "evaluate": (
            {
                "prepared": new / "prepared",
                "gen0": cs,
                "loop-model": models / "unet.pt",
                "completion-model": models / "completion.pt",
                "metrics": new / "m.json",
                "plot": new / "m.csv",
                "panels": work / "results",
            },
            "panels",
            "which this stage does not write",
        ),
        "synthesize": ({"out": work}, "out", "which this stage does not write"),
        "figures": (
            {"logs": str(work / "log_{k}.png"), "out": work / "log_1.png"},
            "out",
            INPUT,
        ),
    }


@pytest.mark.parametrize(
    "stage",
    [
        "predict",
        "fill",
        "train",
        "train_completion",
        "train_guided",
        "evaluate",
        "synthesize",
        "figures",
    ],
)
def test_every_stage_refuses_outputs_over_inputs_before_any_work(work, tmp_path, stage):
    options, refused, problem = other_stage_options(work)[stage]
    path = options[refused]
    stage_case(work, tmp_path, stage, options, path, problem)
    assert not (work / "new").exists()


# ---------------------------------------------------------------- seeds and the speed bench


def run_module(module: str, args: list, cwd: Path):

    root = ROOT
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", module, *map(str, args)]
    return subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S
    )


@pytest.mark.parametrize(
    ("option", "name", "problem"),
    [
        ("--markdown", "notes.md", "so seeds did not write it"),
        ("--out", "notes.txt", "give a path ending .json"),
    ],
)
def test_seeds_refuses_a_file_it_did_not_write_before_reading_experiments(
    work, tmp_path, option, name, problem
):
    path = work / name
    path.write_text("# my own notes\n")
    before = snapshot(work)
    result = run_module("depthloop.evaluation.seeds", [option, path], work)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"seeds: error: {path}: ")
    assert problem in result.stderr
    assert snapshot(work) == before


def test_speed_bench_refuses_an_output_inside_its_input_before_timing(work, tmp_path):
    out = tree(work) / "bench.json"
    before = snapshot(work)
    result = run_module("tools.speed", ["--prepared", tree(work), "--out", out], work)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"bench: error: {out}: ")
    assert INPUT in result.stderr
    assert snapshot(work) == before
