"""Table 2 over seeds: runs found as DVC experiment refs, statistics paired by run."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml

from depthloop.evaluation.seeds import runs, seeds_markdown, spread, step, summarise_runs


def git(cwd, *args) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, check=True, capture_output=True, text=True
    ).stdout


def commit_run(repo, seed: int, accuracies: list[float], guided_mae: float) -> str:
    params = {
        "loop": {"iterations": {"1": {"prev": 0}, "2": {"prev": 1}}},
        "train": {"seed": seed},
        "completion": {"seed": seed},
        "guided": {"seed": seed},
    }
    (repo / "params.yaml").write_text(yaml.safe_dump(params))
    (repo / "metrics").mkdir(exist_ok=True)
    for k, value in enumerate(accuracies, start=1):
        row = {"k": k, "accuracy": value, "corrected_pixels": 50.0 + k, "hole_mae_px": 3.0 - k}
        (repo / f"metrics/iter_{k}.json").write_text(json.dumps(row))
    evaluate = {"completion": {"hole_mae_px": 2.5}, "guided_gt": {"hole_mae_px": guided_mae}}
    (repo / "metrics/evaluate.json").write_text(json.dumps(evaluate))
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", f"seed {seed}")
    return git(repo, "rev-parse", "HEAD").strip()


@pytest.fixture
def repo(tmp_path, monkeypatch):
    git(tmp_path, "init", "-q")
    git(tmp_path, "config", "user.email", "t@example.com")
    git(tmp_path, "config", "user.name", "t")
    head = commit_run(tmp_path, 0, [40.0, 60.0], 0.6)
    # experiments: commits on top of HEAD, referenced as DVC stores them, HEAD checked out again
    for seed, accuracies, mae in ((1, [42.0, 61.0], 0.62), (2, [44.0, 65.0], 0.58)):
        exp = commit_run(tmp_path, seed, accuracies, mae)
        git(tmp_path, "update-ref", f"refs/exps/{head[:2]}/{head[2:]}/seed-{seed}", exp)
        git(tmp_path, "reset", "-q", "--hard", head)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_runs_are_the_commit_and_its_experiments(repo):
    found = runs()
    assert list(found) == ["HEAD", "seed-1", "seed-2"]


def test_summary_pairs_the_steps_by_run(repo):
    summary = summarise_runs(runs())
    assert summary["loop"]["1"]["accuracy"] == pytest.approx({"mean": 42.0, "sd": 2.0, "n": 3})
    rise = summary["steps"]["1->2"]["accuracy"]  # +20, +19, +21
    assert rise["mean"] == pytest.approx(20.0) and rise["within_noise"] is False
    # +1 in every run: no spread, a real change however small
    assert summary["steps"]["1->2"]["corrected_pixels"]["within_noise"] is False
    assert summary["methods"]["guided_gt"]["hole_mae_px"]["mean"] == pytest.approx(0.6)
    assert "guided_self" not in summary["methods"]  # absent from a run: left out
    assert [run["seeds"] for run in summary["runs"].values()] == [(0, 0, 0), (1, 1, 1), (2, 2, 2)]
    text = seeds_markdown(summary)
    assert "| 1 | 42.00 ± 2.00 |" in text and "| 1->2 | 20.00 ± 1.00 |" in text


def test_spread_and_step_tables():
    assert spread([1.0, 3.0, float("nan")]) == {"mean": 2.0, "sd": pytest.approx(2**0.5), "n": 2}
    assert step([1.0, 2.0, 3.0], [1.1, 1.9, 3.0])["within_noise"] is True
