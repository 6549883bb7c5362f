"""A run on a real Cityscapes tree renders nothing of the embedded dataset."""

from __future__ import annotations

import yaml

from depthloop.pipeline.synthesize import PLACEHOLDER_FILE
from tests.helpers import (
    BAD_TREE_COUNTS,
    ROOT,
    base_params,
    prepare_args,
    run_stage,
    tiny_params,
    write_tiny_tree,
)


def test_synthesize_shows_its_progress_bar_when_it_renders(tmp_path):
    """The control of the placeholder test's check that nothing was rendered."""
    result = run_stage("synthesize", ["--out", str(tmp_path / "out")], tmp_path, tiny_params())
    assert result.returncode == 0, result.stderr[-2000:]
    assert "synthesize:" in result.stderr and "frame/s" in result.stderr


def test_synthesize_writes_only_a_placeholder_for_cityscapes(tmp_path):
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(tmp_path / "cityscapes")}
    out = tmp_path / "synthetic"
    result = run_stage("synthesize", ["--out", str(out)], tmp_path, params)
    assert result.returncode == 0, result.stderr[-2000:]
    assert sorted(p.name for p in out.rglob("*")) == [PLACEHOLDER_FILE]
    assert "data.root" in (out / PLACEHOLDER_FILE).read_text()
    # nothing was rendered: rendering shows its progress bar ("synthesize: ... frame/s")
    assert "synthesize:" not in result.stderr and "frame/s" not in result.stderr
    first = (out / PLACEHOLDER_FILE).read_bytes()
    params["data"]["root"] = str(tmp_path / "elsewhere")  # data.root is prepare's, not its
    assert run_stage("synthesize", ["--out", str(out)], tmp_path, params).returncode == 0
    assert (out / PLACEHOLDER_FILE).read_bytes() == first  # the same output: prepare not rerun


def test_prepare_reads_the_cityscapes_root_beside_the_placeholder(tmp_path):
    root, out = tmp_path / "cityscapes", tmp_path / "out"
    write_tiny_tree(root, BAD_TREE_COUNTS)
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(root)}
    synthetic = tmp_path / "unused"
    assert run_stage("synthesize", ["--out", str(synthetic)], tmp_path, params).returncode == 0
    result = run_stage("prepare", prepare_args(out), tmp_path, params)
    assert result.returncode == 0, result.stderr[-2000:]
    frames = (out / "prepared" / "frames.csv").read_text().splitlines()[1:]
    assert len(frames) == sum(BAD_TREE_COUNTS.values())


def test_dvc_reruns_synthesize_when_the_source_changes():
    stage = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["synthesize"]
    assert "data.source" in stage["params"]
