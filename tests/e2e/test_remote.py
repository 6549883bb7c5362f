"""DVC remotes share the cache: push from one clone, pull into a fresh one, nothing to rerun."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from tests.helpers import run

# on the worker that holds the shared repro (conftest.py), with test_pipeline.py
pytestmark = pytest.mark.xdist_group("reproduced")


def file_hashes(project: Path) -> dict[str, str]:
    """sha256 of every file under data/ and models/, by path relative to ``project``."""
    return {
        str(path.relative_to(project)): hashlib.sha256(path.read_bytes()).hexdigest()
        for folder in ("data", "models")
        for path in sorted((project / folder).rglob("*"))
        if path.is_file()
    }


def test_push_then_pull_into_a_fresh_clone(reproduced_copy, tmp_path):
    project = reproduced_copy  # the shrunk pipeline after dvc repro, copied
    # the copy needs no rerun (the default pipeline: the learned one has not run)
    assert "up to date" in run(["dvc", "status", "dvc.yaml"], project).stdout
    run(["dvc", "remote", "add", "-d", "local", str(tmp_path / "remote")], project)
    # the default pipeline's outputs: the learned pipeline's have not been made, so a plain
    # `dvc pull` would find nothing to check out for them
    run(["dvc", "push", "dvc.yaml"], project)
    run(["git", "config", "user.email", "ci@depthloop.invalid"], project)
    run(["git", "config", "user.name", "depthloop CI"], project)
    run(["git", "add", "-A"], project)  # this test's own repository: everything is meant
    run(["git", "commit", "-q", "-m", "shrunk pipeline"], project)
    in_git = set(run(["git", "ls-files"], project).stdout.split())
    assert {"dvc.lock", "metrics/iter_1.json", "metrics/prepare.json"} <= in_git  # cache: false
    assert not any(name.startswith(("data/gen_", "models/unet")) for name in in_git)  # in DVC

    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(project), str(clone)], tmp_path)
    assert not (clone / "data" / "gen_1").exists()  # the data is not in git
    run(["dvc", "pull", "dvc.yaml"], clone)
    origin_files = file_hashes(project)
    assert {"models/unet_1.pt", "models/completion.pt"} <= set(origin_files)
    assert any(name.startswith("data/gen_1/") for name in origin_files)
    assert file_hashes(clone) == origin_files
    status = run(["dvc", "status", "dvc.yaml"], clone).stdout
    assert "Data and pipelines are up to date." in status, status
    assert "Running stage" not in run(["dvc", "repro"], clone).stdout
    assert "in sync" in run(["dvc", "status", "--cloud", "dvc.yaml"], clone).stdout
