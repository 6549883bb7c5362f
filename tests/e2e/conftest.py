"""Every test in tests/e2e/ runs the pipeline, stage processes or a cluster: marked slow here,
by its folder, so ``python -m pytest -m "not slow"`` (or ``python -m pytest tests/unit``) skips
them while developing. The fixtures: the reproduced shrunk project, and the user's folder the
command's cases run in (``work``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.helpers import run, shrunk_project, write_user_folder

E2E = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if E2E in Path(item.path).resolve().parents:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory) -> Path:
    """The shrunk project after one real ``dvc repro``: test_pipeline reads it as it is,
    test_remote pushes and pulls a copy (``reproduced_copy``); one run serves both."""
    project = shrunk_project(tmp_path_factory.mktemp("pipeline"))
    run(["dvc", "repro"], project)
    return project


@pytest.fixture
def reproduced_copy(reproduced, tmp_path) -> Path:
    """A copy of ``reproduced`` (git, DVC cache and all) that a test may change."""
    copy = tmp_path / "origin"
    shutil.copytree(reproduced, copy, symlinks=True)
    return copy


@pytest.fixture
def work(tmp_path) -> Path:
    """The user's folder (``write_user_folder``): a tree, checkpoints, notes; every case of the
    command snapshots it (a module may define its own ``work``)."""
    return write_user_folder(tmp_path / "work")
