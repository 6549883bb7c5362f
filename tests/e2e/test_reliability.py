"""Reliability at stage level: bad input fails cleanly, outputs are atomic, runs are repeatable,
and the source dataset is never written.

The unit tables for the same errors live in test_cityscapes.py and test_params.py; here each
case runs a real stage as a subprocess and checks what a user sees: exit code 2, one line
``<stage>: error: <file>: ...`` and no traceback, and nothing written.
"""

from __future__ import annotations

import hashlib
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from depthloop.io.atomic import atomic_dir, atomic_file
from depthloop.io.cityscapes import Frame, frame_path, write_png
from depthloop.io.temporaries import TMP_MARKER, TMP_PREFIX, temporary_proof
from tests.helpers import (
    BAD_TREE_COUNTS,
    SHRUNK,
    base_params,
    forkserver,
    prepare_args,
    run,
    run_stage_forked,
    shrunk_project,
    write_tiny_tree,
)

# each stage case runs in a process forked from a forkserver that imported the stages once
FORKSERVER = forkserver(["depthloop.cli", "stages.prepare", "stages.train", "tests.helpers"])


def run_stage(stage: str, args: list[str], cwd: Path, params: dict):
    """``python -m stages.<stage> ARGS`` in ``cwd`` with ``params``, in a forked process."""
    return run_stage_forked(FORKSERVER, stage, args, cwd, params)


LAST_FRAME = Frame("test", "city2", 0, 0)  # read last: earlier frames are half-written by then


# ---------------------------------------------------------------- stage errors on bad input


def train_args(out: Path, prepared: Path) -> list[str]:
    return [
        "--k",
        "1",
        "--prepared",
        str(prepared),
        "--target",
        str(out / "gen_0"),
        "--model",
        str(out / "unet_1.pt"),
        "--log",
        str(out / "iter_1.tsv"),
        "--resume",
        str(out / "resume_1.pt"),
    ]


def error_line(stderr: str) -> str:
    """The last line of stderr (progress bars redraw with carriage returns)."""
    lines = [line for line in re.split(r"[\r\n]", stderr) if line.strip()]
    return lines[-1] if lines else ""


def assert_clean_failure(result, stage: str, bad_path: Path | str, problem: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    line = error_line(result.stderr)
    assert line.startswith(f"{stage}: error: {bad_path}: "), line
    assert problem in line, line


def assert_nothing_written(out: Path) -> None:
    left = sorted(p.relative_to(out) for p in out.rglob("*")) if out.exists() else []
    assert left == [], f"a failed stage left {left}"


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def replace_with_gif(path: Path) -> None:
    path.write_bytes(b"GIF89a\x01\x00\x01\x00\x00\x00\x00;")


def write_8bit(path: Path) -> None:
    write_png(path, np.full((32, 48), 7, np.uint8))


def write_smaller(path: Path) -> None:
    write_png(path, np.full((30, 40), 300, np.uint16))


def left(root: Path) -> Path:
    return frame_path(root, "leftImg8bit", LAST_FRAME)


def disparity(root: Path) -> Path:
    return frame_path(root, "disparity", LAST_FRAME)


def camera(root: Path) -> Path:
    return frame_path(root, "camera", LAST_FRAME)


# (case, file the error must name, what to do to it, text the message must hold)
BAD_FILES = [
    ("truncated_png", left, truncate, "truncated PNG (no IEND chunk)"),
    ("not_a_png", disparity, replace_with_gif, "not a PNG file (wrong signature)"),
    ("8bit_disparity", disparity, write_8bit, "expected a 16-bit single-channel disparity PNG"),
    ("size_mismatch", disparity, write_smaller, "size 40x30 does not match"),
    ("no_disparity", disparity, Path.unlink, "has a left image but no disparity file"),
    ("no_camera", camera, Path.unlink, "has a left image but no camera file"),
]


@pytest.mark.parametrize(
    ("bad_file", "damage", "problem"),
    [case[1:] for case in BAD_FILES],
    ids=[case[0] for case in BAD_FILES],
)
def test_prepare_rejects_bad_file(tmp_path, bad_file, damage, problem):
    root, out = tmp_path / "cityscapes", tmp_path / "out"
    write_tiny_tree(root, BAD_TREE_COUNTS)
    damage(bad_file(root))
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(root)}
    result = run_stage("prepare", prepare_args(out), tmp_path, params)
    assert_clean_failure(result, "prepare", bad_file(root), problem)
    assert_nothing_written(out)


def test_prepare_rejects_empty_split(tmp_path):
    root, out = tmp_path / "cityscapes", tmp_path / "out"
    write_tiny_tree(root, BAD_TREE_COUNTS)
    for image in (root / "leftImg8bit" / "val").rglob("*.png"):
        image.unlink()
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(root)}
    result = run_stage("prepare", prepare_args(out), tmp_path, params)
    problem = "split 'val' has no *_leftImg8bit.png images"
    assert_clean_failure(result, "prepare", root / "leftImg8bit" / "val", problem)
    assert_nothing_written(out)


def test_prepare_rejects_root_that_is_not_cityscapes(tmp_path):
    root, out = tmp_path / "photos", tmp_path / "out"
    write_png(root / "images" / "a.png", np.zeros((4, 4, 3), np.uint8))
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(root)}
    result = run_stage("prepare", prepare_args(out), tmp_path, params)
    assert_clean_failure(result, "prepare", root, "not a Cityscapes layout (no leftImg8bit/")
    assert_nothing_written(out)


BAD_PARAMS = [
    ("epochs_0", "train", ("train", "epochs"), 0, "train.epochs must be a positive integer"),
    ("K_0", "prepare", ("loop",), {"iterations": {}, "final": 0}, "loop.final must be a pos"),
    (
        "loop_not_a_chain",
        "prepare",
        ("loop",),
        {"iterations": {"1": {"prev": 0}, "3": {"prev": 1}}, "final": 3},
        "loop.iterations is not a chain: 3: {'prev': 1}",
    ),
    ("unknown_key", "train", ("train", "epoch"), 3, "unknown key(s) ['train.epoch']"),
]


@pytest.mark.parametrize(
    ("stage", "key", "value", "problem"),
    [case[1:] for case in BAD_PARAMS],
    ids=[case[0] for case in BAD_PARAMS],
)
def test_stage_rejects_invalid_params(tmp_path, stage, key, value, problem):
    root, out = tmp_path / "cityscapes", tmp_path / "out"
    write_tiny_tree(root, BAD_TREE_COUNTS)
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(root)}
    *sections, name = key
    node = params
    for section in sections:
        node = node[section]
    node[name] = value
    args = prepare_args(out) if stage == "prepare" else train_args(out, root)
    result = run_stage(stage, args, tmp_path, params)
    assert_clean_failure(result, stage, "params.yaml", problem)
    assert_nothing_written(out)


# ------------------------------------------------------------------------- atomic outputs


def test_atomic_outputs_sweep_what_a_killed_run_left(tmp_path):
    """SIGKILL skips ``finally``: the next write of the same output removes its temporaries
    (each holding its proof), and only its own (other outputs' temporaries in the same folder
    are kept)."""
    stale_dir = tmp_path / ".tmp-pred_1.abcd1234"
    stale_file = tmp_path / ".tmp-iter_1.abcd1234.json"
    others = [tmp_path / ".tmp-pred_10.abcd1234", tmp_path / ".tmp-iter_1.abcd1234.tsv"]
    for folder in (stale_dir, others[0]):
        (folder / "disparity").mkdir(parents=True)
        (folder / TMP_MARKER).write_bytes(temporary_proof(folder.name))
    stale_file.write_text("{")
    lock = stale_file.with_name(stale_file.name + ".lock")
    lock.write_bytes(temporary_proof(lock.name))  # the killed writer's, free
    others[1].write_text("epoch")
    with atomic_dir(tmp_path / "pred_1") as tmp:
        (tmp / "a.png").write_bytes(b"x")
        assert not stale_dir.exists()
    with atomic_file(tmp_path / "iter_1.json") as tmp:
        tmp.write_text("{}")
        assert not stale_file.exists()
    assert (tmp_path / "pred_1" / "a.png").read_bytes() == b"x"
    assert (tmp_path / "iter_1.json").read_text() == "{}"
    assert all(path.exists() for path in others)


def test_atomic_dir_leaves_nothing_when_the_writer_fails(tmp_path):
    (tmp_path / "gen_1").mkdir()
    (tmp_path / "gen_1" / "old.png").write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_dir(tmp_path / "gen_1") as tmp:
        (tmp / "new.png").write_bytes(b"half")
        raise RuntimeError("killed mid-write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen_1"]
    assert (tmp_path / "gen_1" / "old.png").read_bytes() == b"old"


# ------------------------------------------------- shared pipeline runs on a read-only source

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
SHARED_RUNS = pytest.mark.xdist_group("reliability_runs")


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
