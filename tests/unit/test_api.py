"""The README's Python API example runs as written, and the public names resolve lazily."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np

import depthloop
from tests.helpers import (
    ROOT,
    run_cli,
    tiny_frame_arrays,
    tree_files,
    write_tiny_tree,
)


def readme_example() -> str:
    """The first ```python block under the README's ``## Python API`` heading."""
    section = (ROOT / "README.md").read_text().split("## Python API", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, "the README's Python API section holds a python block"
    return match.group(1)


def test_readme_example_fills_a_frame_as_written(tmp_path, monkeypatch):
    rgb, measured, _ = tiny_frame_arrays(0, 64, 32)
    depthloop.write_png(tmp_path / "frame_disparity.png", measured)
    depthloop.write_png(tmp_path / "frame_leftImg8bit.png", rgb)
    depthloop.write_png(tmp_path / "frame_rightImg8bit.png", np.roll(rgb, -2, axis=1))
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_example(), "README.md", "exec"), {})
    filled = depthloop.read_disparity(tmp_path / "frame_filled_disparity.png")
    assert filled.shape == measured.shape
    assert np.array_equal(filled[measured > 0], measured[measured > 0])
    assert (filled[measured == 0] > 0).all()
    default = depthloop.read_disparity(tmp_path / "frame_default.png")  # fill_tree's file
    assert np.array_equal(default[measured > 0], measured[measured > 0])
    assert (default[measured == 0] > 0).all()


def test_fill_tree_fills_a_tree_as_the_command_does(tmp_path):
    write_tiny_tree(tmp_path / "tree", {"test": 2, "val": 1})
    report = depthloop.fill_tree(tmp_path / "tree", tmp_path / "api", method="nearest")
    assert report.frames == 3 and report.method == "nearest"
    assert run_cli(["fill", tmp_path / "tree", tmp_path / "cli", "--method", "nearest"]) == 0
    assert tree_files(tmp_path / "api") == tree_files(tmp_path / "cli")
    shard = depthloop.fill_tree(
        tmp_path / "tree", tmp_path / "shard", method="nearest", shard="1/2"
    )
    assert shard.frames == 1
    try:  # the command's guards: an existing OUTPUT is kept without overwrite=True
        depthloop.fill_tree(tmp_path / "tree", tmp_path / "api", method="nearest")
    except depthloop.DepthloopError as error:
        assert "exists; pass --overwrite" in str(error)
    else:
        raise AssertionError("an existing output was replaced")


def test_classical_filler_has_the_same_interface():
    rgb, measured, _ = tiny_frame_arrays(1, 64, 32)
    filled = depthloop.classical_filler("weighted_median").fill(measured, rgb)
    assert filled.confidence is None and (filled.disparity > 0).all()
    assert np.array_equal(filled.disparity[measured > 0], measured[measured > 0])


def test_every_public_name_resolves_and_unknown_names_raise():
    for name in depthloop.__all__:
        assert getattr(depthloop, name) is not None, name
    try:
        depthloop.no_such_function  # noqa: B018
    except AttributeError as error:
        assert "no_such_function" in str(error)
    else:
        raise AssertionError("an unknown name resolved")


def test_importing_depthloop_loads_no_torch():
    code = "import sys, depthloop; print('torch' in sys.modules, 'cv2' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
