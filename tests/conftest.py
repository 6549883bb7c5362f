"""Shared fixtures: tiny Cityscapes trees (built by tests/helpers.py) and one torch thread;
the order the tests are handed to the pytest-xdist workers in."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from depthloop.io.cityscapes import Frame
from tests.helpers import write_tiny_tree

# The units pytest-xdist hands out (pyproject.toml: --dist loadgroup, in collection order), the
# longest first so that no long one starts last: the xdist groups (tests sharing a fixture of
# module or session scope) in this order, then these long tests, then the rest as collected
# (tests/e2e before tests/unit). Only the order changes: every test still runs.
FIRST_GROUPS = ("reproduced", "interrupted_repro", "cluster_faults", "cluster")
FIRST_TESTS = (
    "test_tools.py::test_speed_times_every_row_at_a_tiny_size",
    "test_distributed.py::",
    "test_processes.py::test_sharded_predict_and_fill_match_one_process",
)


def _start_rank(item: pytest.Item) -> int:
    group = item.get_closest_marker("xdist_group")
    if group is not None:
        name = group.args[0] if group.args else group.kwargs.get("name")
        if name in FIRST_GROUPS:
            return FIRST_GROUPS.index(name)
    for rank, test in enumerate(FIRST_TESTS, start=len(FIRST_GROUPS)):
        if test in item.nodeid:
            return rank
    return len(FIRST_GROUPS) + len(FIRST_TESTS)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_start_rank)  # stable: collection order within a rank


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture
def tiny_tree(tmp_path) -> tuple[Path, list[Frame]]:
    root = tmp_path / "cityscapes"
    return root, write_tiny_tree(root, {"train": 4, "val": 2, "test": 2})


@pytest.fixture
def prepared_tree(tiny_tree, tmp_path):
    """The tiny tree through the prepare stage at 32x16: (prepared, gen_0, metrics)."""
    from depthloop.pipeline.prepare import prepare

    root, _ = tiny_tree
    prepared, gen0 = tmp_path / "prepared", tmp_path / "gen_0"
    metrics = prepare(
        root,
        prepared,
        gen0,
        tmp_path / "panels",
        splits=["train", "val", "test"],
        width=32,
        height=16,
        resize="nearest",
        panels=1,
    )
    return prepared, gen0, metrics
