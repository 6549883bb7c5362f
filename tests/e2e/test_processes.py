"""What runs in worker processes gives the bytes one process gives, and the installed script
reports errors as the command does: each test here starts processes of its own."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from depthloop.data.synthetic.randomised import RandomisedRanges
from depthloop.network.checkpoint import MISSING_FIX
from depthloop.pipeline.fill import fill_generation as fill
from depthloop.pipeline.predict import predict_generation as predict
from depthloop.pipeline.synthesize_randomised import synthesize_randomised
from tests.helpers import SUBPROCESS_TIMEOUT_S, tiny_loop_checkpoint, write_tiny_tree


def files_of(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_sharded_predict_and_fill_match_one_process(prepared_tree, tmp_path):
    prepared, gen0, _ = prepared_tree
    model = tiny_loop_checkpoint(tmp_path / "unet.pt")
    for workers in (1, 2):
        predict(model, prepared, tmp_path / f"pred{workers}", batch_size=2, workers=workers)
        fill(gen0, tmp_path / f"pred{workers}", gen0, prepared, tmp_path / f"gen{workers}",
             workers=workers)  # fmt: skip
    for kind in ("pred", "gen"):
        one, two = files_of(tmp_path / f"{kind}1"), files_of(tmp_path / f"{kind}2")
        assert one and one == two, kind


def test_randomised_scenes_do_not_depend_on_the_worker_count(tmp_path):
    ranges = RandomisedRanges(
        fx_px=(80.0, 320.0),
        baseline_m=(0.05, 0.5),
        nearest_disparity_px=(6.0, 24.0),
        background_disparity_px=(1.0, 4.0),
        objects=(2, 4),
        plain_probability=0.2,
    )
    kwargs = dict(width=160, height=96, seed=3, ranges=ranges, search_margin_px=2.0, block_size=5)
    splits = {"train": 2, "val": 1}
    for workers in (1, 2):
        synthesize_randomised(tmp_path / f"w{workers}", splits, workers=workers, **kwargs)
    one, two = files_of(tmp_path / "w1"), files_of(tmp_path / "w2")
    assert one and one == two


def test_installed_script_reports_error_and_exit_code(tmp_path):
    script = Path(sys.executable).with_name("depthloop")
    if not script.exists():
        pytest.skip(f"{script} is not installed (pip install -e .)")
    write_tiny_tree(tmp_path / "tree", {"test": 1})
    missing = tmp_path / "nowhere.pt"
    result = subprocess.run(
        [script, "fill", tmp_path / "tree", tmp_path / "out", "--model", missing],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        check=False,
    )
    assert result.returncode == 2
    assert result.stderr == f"depthloop: error: {missing}: checkpoint missing; {MISSING_FIX}\n"
    assert not (tmp_path / "out").exists()
