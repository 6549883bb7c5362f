"""End to end: the real ``dvc repro`` on a shrunk configuration, in a copy of the project."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

SHRUNK = {
    "synthesize": {
        "width": 160,
        "height": 80,
        "frames": {"train": 6, "val": 2, "test": 3},
        "fx_px": 176.7,
        "max_disparity": 32,
        "workers": 1,
    },
    "prepare": {"width": 64, "height": 48, "panels": 1},
    "loop": {"iterations": {"1": {"prev": 0}, "2": {"prev": 1}}, "final": 2},
    "train": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "num_workers": 0},
    # the mix with the randomised scenes is exercised here, though params.yaml leaves it off
    "guided": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "use_randomised": True},
    "randomised": {
        "width": 64,
        "height": 48,
        "frames": {"train": 3, "val": 2},
        "workers": 1,
        "nearest_disparity_px": [4.0, 12.0],
    },
    "shifted": {
        "width": 96,
        "height": 48,
        "fx_px": 212.0,
        "max_disparity": 32,
        "frames": {"test": 3},
    },
    "predict": {"batch_size": 4},
    "completion": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "timing_frames": 2},
}


def shrunk_project(destination: Path, overrides: dict = SHRUNK) -> Path:
    """Copy the pipeline into ``destination`` as its own git + DVC repository, shrunk."""
    destination.mkdir(parents=True, exist_ok=True)
    for name in ("dvc.yaml", "params.yaml", ".dvcignore", "pyproject.toml"):
        shutil.copy(ROOT / name, destination / name)
    for package in ("stages", "depthloop"):
        shutil.copytree(
            ROOT / package, destination / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    params = yaml.safe_load((destination / "params.yaml").read_text())
    for section, values in overrides.items():
        params[section] |= values
    (destination / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    run(["git", "init", "-q"], destination)
    run(["dvc", "init", "-q"], destination)
    run(["dvc", "config", "core.analytics", "false"], destination)
    return destination


def run(command: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(cwd), OMP_NUM_THREADS="1")
    bin_dir = str(Path(sys.executable).parent)  # the venv's dvc, torchrun and python
    env["PATH"] = bin_dir + os.pathsep + env["PATH"]
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"{command} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


@pytest.fixture(scope="module")
def repro(tmp_path_factory) -> Path:
    project = shrunk_project(tmp_path_factory.mktemp("pipeline"))
    run(["dvc", "repro"], project)
    return project


def test_repro_writes_every_generation_and_table(repro):
    for k in (0, 1, 2):
        assert any((repro / f"data/gen_{k}/disparity/test").rglob("*_disparity.png"))
    shown = json.loads(run(["dvc", "metrics", "show", "--json"], repro).stdout)
    files = next(iter(shown.values()))["data"]
    rows = {path: entry["data"] for path, entry in files.items()}
    assert set(rows) >= {
        "metrics/iter_1.json",
        "metrics/iter_2.json",
        "metrics/prepare.json",
        "metrics/completion.json",
    }
    for k in (1, 2):
        row = rows[f"metrics/iter_{k}.json"]
        assert row["k"] == k and row["frames"] == 3
        assert 0.0 <= row["corrected_pixels"] <= 100.0
        assert row["hole_mae_px"] > 0.0
    assert rows["metrics/completion.json"]["ms_per_frame"] > 0.0
    methods = {"nearest", "background", "weighted_median", "loop_final", "completion"}
    methods |= {"guided_gt", "guided_self"}
    for name in ("metrics/evaluate.json", "metrics/evaluate_shifted.json"):
        assert methods <= set(rows[name]), name
        assert all(rows[name][m]["hole_mae_px"] >= 0.0 for m in methods), name
        assert rows[name]["guided_gt"]["kind"] == "learned"
    assert "accuracy" not in rows["metrics/evaluate_shifted.json"]["completion"]
    real = rows["metrics/evaluate_real.json"]
    assert methods <= set(real) and real["frames"] == 2
    assert all(0 < real[m]["band_pct_of_holes"] < 100 for m in methods)
    assert real["guided_gt"]["expected_error_px"] > 0
    panels = sorted(p.name for p in (repro / "metrics/panels/evaluate_real").glob("*.png"))
    assert panels == ["middlebury_000000_000019.png", "middlebury_000001_000019.png"]
    assert (repro / "models/guided/self.pt").is_file()
    assert (repro / "metrics/train/iter_2.tsv").read_text().startswith("epoch\t")
    assert (repro / "metrics/figure11.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_second_repro_runs_nothing(repro):
    status = run(["dvc", "status"], repro).stdout
    assert "up to date" in status, status
    assert "Running stage" not in run(["dvc", "repro"], repro).stdout
