"""Shared fixtures: tiny Cityscapes trees (built by tests/helpers.py) and one torch thread."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from depthloop.io.cityscapes import Frame
from tests.helpers import write_tiny_tree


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
