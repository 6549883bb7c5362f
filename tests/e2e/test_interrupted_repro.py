"""A ``dvc repro`` killed mid-stage, then run again, on a read-only source tree outside the
project: the killed stage left no partial output (its folder appears only complete) and no
temporary, the rerun writes the same bytes and dvc.lock outputs as an uninterrupted run with the
same params and seed, and the source tree is never written.
"""

from __future__ import annotations

import hashlib
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from depthloop.io.temporaries import TMP_PREFIX
from tests.helpers import (
    SHRUNK,
    run,
    shrunk_project,
    write_tiny_tree,
)

TREE_COUNTS = {"train": 96, "val": 4, "test": 4}  # enough frames that predict@1 takes a while


TARGET = "fill@1"  # synthesize -> prepare -> train@1 -> predict@1 -> fill@1


TINY = SHRUNK | {
    "synthesize": {
        "width": 64,
        "height": 32,
        "frames": {"train": 1, "val": 1, "test": 1},
        "fx_px": 70.7,
        "max_disparity": 16,
        "block_size": 5,
        "workers": 1,
    },
    "prepare": {"width": 48, "height": 32, "panels": 1},
    "loop": {"iterations": {"1": {"prev": 0}}, "final": 1},
    "predict": {"batch_size": 1, "workers": 1},
}


KILL_TIMEOUT_S = 240


# the tests of the two runs below share one worker, so each run happens once
SHARED_RUNS = pytest.mark.xdist_group("interrupted_repro")


def file_hashes(project: Path, folders=("data", "models")) -> dict[str, str]:
    """sha256 of every file under ``folders``, by path relative to ``project``."""
    return {
        str(path.relative_to(project)): hashlib.sha256(path.read_bytes()).hexdigest()
        for folder in folders
        for path in sorted((project / folder).rglob("*"))
        if path.is_file()
    }


def snapshot(root: Path) -> dict[str, tuple]:
    """Content hash and mtime of every file, and mtime of every folder, under ``root``."""
    entries = {".": ("dir", root.stat().st_mtime_ns)}
    for path in sorted(root.rglob("*")):
        info = path.stat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "dir"
        entries[str(path.relative_to(root))] = (digest, info.st_mtime_ns)
    return entries


def set_writable(root: Path, writable: bool) -> None:
    bits = stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH
    for path in [root, *root.rglob("*")]:
        mode = path.stat().st_mode
        path.chmod(mode | stat.S_IWUSR if writable else mode & ~bits)


@pytest.fixture(scope="module")
def source_tree(tmp_path_factory):
    """A tiny Cityscapes tree outside every project, read-only, and its snapshot before use."""
    root = tmp_path_factory.mktemp("source") / "cityscapes"
    write_tiny_tree(root, TREE_COUNTS)
    set_writable(root, False)
    before = snapshot(root)
    yield root, before
    set_writable(root, True)


def project_on(source: Path, destination: Path) -> Path:
    overrides = TINY | {"data": {"source": "cityscapes", "root": str(source)}}
    return shrunk_project(destination, overrides)


@pytest.fixture(scope="module")
def uninterrupted(source_tree, tmp_path_factory) -> Path:
    project = project_on(source_tree[0], tmp_path_factory.mktemp("uninterrupted"))
    run(["dvc", "repro", TARGET], project)
    return project


def tmp_entries(folder: Path, prefix: str) -> list[Path]:
    try:
        return [folder / name for name in os.listdir(folder) if name.startswith(prefix)]
    except FileNotFoundError:
        return []


def kill_while_writing(project: Path, output: str) -> dict:
    """Start ``dvc repro``; SIGKILL its whole process group once the temporary folder of
    ``data/<output>`` holds a file. Return what was on disk right after the kill."""
    env = dict(os.environ, PYTHONPATH=str(project), OMP_NUM_THREADS="1")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env["PATH"]
    process = subprocess.Popen(
        ["dvc", "repro", TARGET],
        cwd=project,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches every stage process
    )
    data, prefix = project / "data", f"{TMP_PREFIX}{output}."
    deadline, seen = time.monotonic() + KILL_TIMEOUT_S, None
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if (data / output).exists():
                break  # the real folder appeared first: not atomic (or the kill came too late)
            partial = [tmp for tmp in tmp_entries(data, prefix) if any(tmp.rglob("*.png"))]
            if partial:
                seen = partial[0]
                break
            time.sleep(0.002)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    return {
        "partial_tmp": seen,
        "written_at_kill": sum(1 for _ in seen.rglob("*.png")) if seen and seen.exists() else 0,
        "final_exists": (data / output).exists(),
    }


@pytest.fixture(scope="module")
def interrupted(source_tree, tmp_path_factory):
    """The same params, killed while predict@1 writes, then ``dvc repro`` again."""
    project = project_on(source_tree[0], tmp_path_factory.mktemp("interrupted"))
    at_kill = kill_while_writing(project, "pred_1")
    rerun = run(["dvc", "repro", TARGET], project)
    return project, at_kill, rerun


# ------------------------------------------------------------- the killed run and its rerun


@SHARED_RUNS
def test_killed_stage_leaves_no_partial_output(uninterrupted, interrupted):
    project, at_kill, rerun = interrupted
    assert at_kill["partial_tmp"] is not None, "the kill did not land while predict@1 wrote"
    assert 0 < at_kill["written_at_kill"] < sum(TREE_COUNTS.values())  # truly half-written
    assert not at_kill["final_exists"], "data/pred_1 existed before predict@1 finished"
    assert "Running stage 'predict@1'" in rerun.stdout
    leftovers = [
        path
        for folder in ("data", "models", "metrics")
        for path in (project / folder).rglob(f"{TMP_PREFIX}*")
    ]
    assert leftovers == []
    assert file_hashes(project) == file_hashes(uninterrupted)
    assert "up to date" in run(["dvc", "status", TARGET], project).stdout


@SHARED_RUNS
@pytest.mark.parametrize(
    ("stage", "outputs"),
    [("prepare", ("prepared", "gen_0")), ("predict@1", ("pred_1",)), ("fill@1", ("gen_1",))],
)
def test_same_params_and_seed_give_identical_outputs(uninterrupted, interrupted, stage, outputs):
    """Two independent runs on CPU (the second one's predict and fill after the restart)."""
    again = interrupted[0]
    first = file_hashes(uninterrupted, [f"data/{name}" for name in outputs])
    second = file_hashes(again, [f"data/{name}" for name in outputs])
    assert len(first) >= sum(TREE_COUNTS.values()), f"{stage} wrote too few files"
    assert first == second
    locks = [yaml.safe_load((p / "dvc.lock").read_text()) for p in (uninterrupted, again)]
    assert locks[0]["stages"][stage]["outs"] == locks[1]["stages"][stage]["outs"]


@SHARED_RUNS
def test_source_data_is_never_written(source_tree, uninterrupted, interrupted):
    root, before = source_tree
    read = yaml.safe_load((uninterrupted / "metrics" / "prepare.json").read_text())
    assert read["frames"] == TREE_COUNTS  # the pipeline did read this tree
    assert snapshot(root) == before
