"""What the command says when INPUT lacks something, each case in its own process (forked from
a forkserver that imported depthloop once, as in test_output_guards.py: a real exit status and
a stderr of its own, without seconds of imports per case).

Each message is ``<file>: <problem>; <fix>``: exit 2, one line, no traceback, nothing written
and every input byte-identical (hashed before and after).
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from depthloop.io.cityscapes import Frame, frame_path, write_png
from tests.helpers import (
    ROOT,
    SUBPROCESS_TIMEOUT_S,
    ForkedRun,
    forkserver,
    tiny_confidence_table,
    tiny_frame_arrays,
    tiny_guided_checkpoint,
    write_tiny_tree,
)

CASE_TIMEOUT_S = SUBPROCESS_TIMEOUT_S
FORKSERVER = forkserver(["depthloop.cli", "tests.helpers"])
LOGS: list[Path] = []  # the current test's folder for the runs' logs, outside its work folder


@pytest.fixture(autouse=True)
def _logs(tmp_path_factory):
    LOGS.append(tmp_path_factory.mktemp("logs"))
    yield
    LOGS.pop()


def hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (and the folders, by name)."""
    return {
        str(path.relative_to(root)): (
            "folder" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
        )
        for path in sorted(root.rglob("*"))
    }


def depthloop(*argv, cwd: Path) -> subprocess.CompletedProcess:
    """``depthloop ARGV`` (what ``python -m depthloop`` runs: depthloop.cli.main) in its own
    process, forked; its exit status, stdout and stderr."""
    run = ForkedRun(FORKSERVER, CASE_TIMEOUT_S, argv, cwd, LOGS[-1], separate_stderr=True)
    code = run.wait()
    return subprocess.CompletedProcess(argv, code, run.output, run.errors)


def refused(result: subprocess.CompletedProcess) -> str:
    """The one error line of a refused run (exit 2, no traceback)."""
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("depthloop: error: "), result.stderr
    return lines[-1]


@pytest.fixture
def work(tmp_path):
    """A work folder with a tiny tree (right views), one frame's files and a guided model."""
    write_tiny_tree(tmp_path / "tree", {"test": 2})
    rgb, measured, _ = tiny_frame_arrays(0)
    write_png(tmp_path / "one_disparity.png", measured)
    write_png(tmp_path / "one_left.png", rgb)
    write_png(tmp_path / "one_right_small.png", rgb[:, :-2])
    tiny_guided_checkpoint(tmp_path / "guided.pt")
    tiny_confidence_table(tmp_path / "models" / "confidence.json")  # calibrates its confidence
    (tmp_path / "folder.pt").mkdir()
    return tmp_path


def check_unchanged(work: Path, before: dict[str, str]) -> None:
    assert hashes(work) == before


def test_default_with_rgb_but_no_right_names_the_missing_right_view(work):
    before = hashes(work)
    line = refused(
        depthloop("fill", "one_disparity.png", "out.png", "--rgb", "one_left.png", cwd=work)
    )
    assert "one_left.png: given with --rgb, but no --right" in line
    assert "pass --right PATH" in line and "--method background" in line
    check_unchanged(work, before)


@pytest.mark.parametrize("case", ["some_frames", "empty_folder", "split_without"])
def test_tree_missing_right_views_names_the_background_fill(work, case):
    tree = work / "tree"
    argv = ["fill", tree, "out"]
    if case == "some_frames":
        (frame_path(tree, "rightImg8bit", Frame("test", "city0", 0, 1))).unlink()
    elif case == "empty_folder":
        shutil.rmtree(tree / "rightImg8bit")
        (tree / "rightImg8bit").mkdir()
    else:  # a second split, without right views, asked for with --splits
        write_tiny_tree(work / "other", {"val": 1}, with_right=False)
        for kind in ("leftImg8bit", "disparity", "disparity_gt", "camera"):
            shutil.move(work / "other" / kind / "val", tree / kind / "val")
        argv += ["--splits", "val"]
    before = hashes(work)
    line = refused(depthloop(*argv, cwd=work))
    assert "rightImg8bit" in line and "--method background" in line, line
    check_unchanged(work, before)


@pytest.mark.parametrize(
    ("confidence", "output"), [("out", "out"), ("out/conf", "out"), ("conf", "conf/out")]
)
def test_confidence_overlapping_output_is_called_output(work, confidence, output):
    before = hashes(work)
    result = depthloop(
        "fill", "tree", output, "--model", "guided.pt", "--confidence", confidence, cwd=work
    )
    line = refused(result)
    assert f"{confidence}: is, holds or lies inside OUTPUT {output}" in line, line
    assert "the input" not in line and "give the confidence its own path" in line
    check_unchanged(work, before)


def test_right_view_of_another_size_says_how_to_fix_it(work):
    before = hashes(work)
    result = depthloop(
        "fill",
        "one_disparity.png",
        "out.png",
        "--rgb",
        "one_left.png",
        "--right",
        "one_right_small.png",
        cwd=work,
    )
    line = refused(result)
    assert "one_disparity.png" in line and "does not match" in line
    assert ";" in line.split("does not match", 1)[1], line  # a fix follows the problem
    check_unchanged(work, before)


def test_wrong_checkpoint_kind_says_which_kind_to_give(work):
    before = hashes(work)
    line = refused(
        depthloop("fill", "tree", "out", "--method", "completion", "--model", "guided.pt", cwd=work)
    )
    assert "guided.pt: is a 'guided_filler' checkpoint, expected" in line
    assert "; give a 'completion_unet' checkpoint" in line, line
    check_unchanged(work, before)


def test_folder_given_as_checkpoint_is_called_a_folder(work):
    before = hashes(work)
    line = refused(depthloop("fill", "tree", "out", "--model", "folder.pt", cwd=work))
    assert "folder.pt: is a folder, not a checkpoint" in line and "missing" not in line
    check_unchanged(work, before)


def test_version_prints_the_installed_package_version():
    from importlib.metadata import version

    result = subprocess.run(
        [sys.executable, "-m", "depthloop", "--version"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=CASE_TIMEOUT_S,
        check=True,
    )
    assert result.stdout.strip() == f"depthloop {version('depthloop')}"
