"""Complete or nothing: what the command leaves when a run is interrupted (SIGINT, SIGTERM,
SIGHUP), killed, fails to write or to commit, or meets another run on the same OUTPUT. An output
is the old one or the complete new one (the swap of --overwrite; OUTPUT and --confidence
committed both or neither), a run that fails leaves no temporary, files get the user's umask, and
the sweep of temporaries removes what a killed run left (proved by its marker or lock) but never
a live run's temporary or a user's file named like one. Each command case runs ``depthloop`` in a
process forked from a forkserver that imported depthloop once (a real exit status, real signals)
and snapshots the user's folder before and after; the in-process cases drive
``depthloop.io.atomic`` as a stage does.
"""

from __future__ import annotations

import errno
import functools
import os
import signal
import time
from pathlib import Path
from typing import cast

import numpy as np
import pytest

from depthloop.cli import main as cli_main
from depthloop.io.atomic import atomic_dir, atomic_file
from depthloop.io.cityscapes import frame_path, write_png
from depthloop.io.guards import MARKER
from depthloop.io.temporaries import LOCK_SUFFIX, TMP_MARKER, TMP_PREFIX, temporary_proof
from tests.helpers import (
    FIRST,
    ForkedRun,
    assert_refused,
    forkserver,
    guided,
    model,
    one_disparity,
    one_frame,
    snapshot,
    temporaries,
    tiny_frame_arrays,
    tree,
    without,
    write_tiny_tree,
)

CASE_TIMEOUT_S = 90  # the commit cases with the guided filler: more than the default
FORKSERVER = forkserver(["depthloop.cli", "tests.helpers", "test_atomic_commit"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ---------------------------------------------------------------------------------- harness


def wait_for_temporary(folder: Path, name: str, run: ForkedRun, files: bool) -> Path:
    """Poll until ``run``'s temporary of ``folder/name`` exists (and holds a PNG if ``files``)."""
    deadline = time.monotonic() + CASE_TIMEOUT_S
    while time.monotonic() < deadline and run.process.is_alive():
        for tmp in folder.glob(f"{TMP_PREFIX}{name}.*"):
            if tmp.name.endswith(".lock"):
                continue
            if not files or any(tmp.rglob("*.png")):
                return tmp
        time.sleep(0.001)
    pytest.fail(f"no temporary of {name} appeared while the run was alive:\n{run.output}")


def many_frames(work: Path, count: int) -> Path:
    root = work / "big"
    write_tiny_tree(root, {"test": count}, with_right=False, with_ground_truth=False)
    return root


# ---------------------------------------------------------------------- complete or nothing


@pytest.mark.parametrize("overwrite", [False, True])
def test_two_fills_on_one_output_each_complete_or_fail_loudly(work, tmp_path, overwrite):
    """The first fill is paused mid-write while a second one runs to the end on the same OUTPUT:
    the second must not sweep the first's live temporary, and the first, resumed, must either
    finish a complete output or fail with a message; no run reports an incomplete success."""
    source, out = many_frames(work, 60), work / "filled"
    argv = ["fill", source, out, "--model", model(work)] + ["--overwrite"] * overwrite
    first = Run(argv, work, tmp_path / "logs")
    live = wait_for_temporary(work, "filled", first, files=True)
    os.kill(first.process.pid, signal.SIGSTOP)
    try:
        second = Run(argv, work, tmp_path / "logs")
        assert second.wait() == 0, second.output
        assert live.exists(), "the second run swept the first one's live temporary"
        assert len(list(out.rglob("*_disparity.png"))) == 60
    finally:
        os.kill(first.process.pid, signal.SIGCONT)
    code = first.wait()
    if overwrite:
        assert code == 0, first.output
        assert "filled 60 frame(s)" in first.last_line
    else:
        assert code == 2, first.output
        assert first.last_line.startswith(f"depthloop: error: {out}: appeared while this run")
    assert len(list(out.rglob("*_disparity.png"))) == 60  # complete, whoever wrote it
    assert list(work.glob(f"{TMP_PREFIX}*")) == []


def test_two_single_file_fills_on_one_output(work, tmp_path):
    """The same with one big frame: the paused run's temporary file must survive the other."""
    big = work / "big.png"
    write_png(big, np.tile(tiny_frame_arrays(0)[1], (32, 32)))  # 1536 x 1024: slow to write
    out = work / "filled.png"
    argv = ["fill", big, out, "--model", model(work)]
    first = Run(argv, work, tmp_path / "logs")
    live = wait_for_temporary(work, "filled", first, files=False)
    os.kill(first.process.pid, signal.SIGSTOP)
    try:
        second = Run(argv, work, tmp_path / "logs")
        assert second.wait() == 0, second.output
        assert live.exists()
        written = out.read_bytes()
    finally:
        os.kill(first.process.pid, signal.SIGCONT)
    assert first.wait() == 2, first.output
    assert "appeared while this run was writing it" in first.last_line
    assert out.read_bytes() == written
    assert list(work.glob(f"{TMP_PREFIX}*")) == []


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_exits_with_one_line_and_removes_temporaries(work, tmp_path, signum, code):
    source = many_frames(work, 60)
    before = snapshot(work)
    result = Run(["fill", source, work / "filled", "--model", model(work)], work, tmp_path)
    wait_for_temporary(work, "filled", result, files=True)
    os.kill(result.process.pid, signum)
    assert result.wait() == code, result.output
    name = signal.Signals(signum).name
    assert result.last_line == f"depthloop: interrupted by {name}; unfinished outputs were removed"
    assert "Traceback" not in result.output
    assert snapshot(work) == before


def test_sighup_removes_temporaries_like_sigterm(work, tmp_path):
    source = many_frames(work, 60)
    before = snapshot(work)
    result = Run(["fill", source, work / "filled", "--model", model(work)], work, tmp_path)
    wait_for_temporary(work, "filled", result, files=True)
    os.kill(result.process.pid, signal.SIGHUP)
    assert result.wait() == 129, result.output
    assert result.last_line.endswith("interrupted by SIGHUP; unfinished outputs were removed")
    assert snapshot(work) == before


def run_in_process(argv: list) -> int:
    try:
        cli_main([str(arg) for arg in argv])
    except SystemExit as exit_:
        return cast(int, exit_.code)  # argparse and the command exit with an int
    return 0


@pytest.mark.parametrize(
    ("code", "words"),
    [(errno.ENOSPC, "no space left on device"), (errno.EROFS, "read-only file system")],
)
def test_write_failure_names_the_output_and_the_cause(work, monkeypatch, capsys, code, words):
    """A full disk or a read-only file system (simulated: neither can be made here)."""
    import depthloop.command.frame_jobs

    def failing_write(path, data):
        raise OSError(code, os.strerror(code), str(path))

    monkeypatch.setattr(depthloop.command.frame_jobs, "write_file", failing_write)
    out = work / "filled"
    before = snapshot(work)
    assert run_in_process(["fill", tree(work), out, "--model", model(work)]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith(f"depthloop: error: {out}: could not be written: {words}"), line
    assert TMP_PREFIX not in line
    assert snapshot(work) == before


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_outputs_get_the_users_umask(work, tmp_path, umask):
    out, single = work / "filled", work / "one.png"
    argv = ["fill", tree(work), out, "--model", model(work)]
    assert Run(argv, work, tmp_path, umask=umask).wait() == 0
    argv = ["fill", one_disparity(work), single, "--model", model(work)]
    assert Run(argv, work, tmp_path, umask=umask).wait() == 0
    folders = [out, *[p for p in out.rglob("*") if p.is_dir()]]
    files = [single, *[p for p in out.rglob("*") if p.is_file()]]
    assert {p.stat().st_mode & 0o777 for p in folders} == {0o777 & ~umask}
    assert {p.stat().st_mode & 0o777 for p in files} == {0o666 & ~umask}


def test_atomic_dir_leaves_nothing_when_the_writer_fails(tmp_path):
    (tmp_path / "gen_1").mkdir()
    (tmp_path / "gen_1" / "old.png").write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_dir(tmp_path / "gen_1") as tmp:
        (tmp / "new.png").write_bytes(b"half")
        raise RuntimeError("killed mid-write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen_1"]
    assert (tmp_path / "gen_1" / "old.png").read_bytes() == b"old"


# ------------------------------------------------------------------ the swap of --overwrite


def _signal_after(function):
    def wrapped(*args):
        result = function(*args)
        os.kill(os.getpid(), signal.SIGINT)
        return result

    return wrapped


def interrupt_right_after_the_exchange() -> None:
    import depthloop.io.atomic as outputs

    outputs._exchange = _signal_after(outputs._exchange)


def interrupt_after_each_rename_without_exchange() -> None:
    import depthloop.io.atomic as outputs

    outputs._exchange = lambda tmp, path: False  # an OS without renameat2: two renames
    outputs.os.rename = _signal_after(os.rename)


@pytest.mark.parametrize(
    "inject", [interrupt_right_after_the_exchange, interrupt_after_each_rename_without_exchange]
)
def test_interrupt_during_the_overwrite_commit_keeps_an_output(work, tmp_path, inject):
    """Before: SIGINT between 'old aside' and 'new in place' exited 130 with no output at all."""
    out = work / "filled"
    assert Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path).wait() == 0
    (out / "disparity" / "old.png").write_bytes(b"from the old output")
    argv = ["fill", tree(work), out, "--method", "nearest", "--overwrite"]
    result = Run(argv, work, tmp_path, setup=inject)
    assert result.wait() == 130, result.output
    assert (out / MARKER).is_file()
    assert len(list(out.rglob("*_disparity.png"))) == 4
    assert not (out / "disparity" / "old.png").exists()  # the new one is complete and in place
    assert list(work.glob(f"{TMP_PREFIX}*")) == []


def test_output_left_aside_by_a_killed_run_is_put_back(work, tmp_path):
    """SIGKILL between the two renames (no handler runs) leaves the old output beside a free
    lock: the next run puts it back instead of sweeping it away."""
    out = work / "filled"
    assert Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path).wait() == 0
    written = snapshot(out)
    aside = work / f"{TMP_PREFIX}filled.deadbeef"
    out.rename(aside.with_name(aside.name + ".old"))
    lock = aside.with_name(aside.name + ".lock")
    lock.write_bytes(temporary_proof(lock.name))
    result = Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path)
    assert result.wait() == 2, result.output
    assert "exists; pass --overwrite to replace it" in result.last_line
    assert snapshot(out) == written
    assert list(work.glob(f"{TMP_PREFIX}*")) == []


# ------------------------------------------------- OUTPUT and --confidence: both or neither


def fail_commit_of(name: str, how: str) -> None:
    """``setup``: the commit of the output named ``name`` fails: it ``appear``s just before (a
    folder or file of someone else's), or its rename is refused (``denied``, EACCES)."""
    import depthloop.io.atomic as outputs

    for attribute in ("_commit_dir", "_commit_file"):
        original = getattr(outputs, attribute)

        def commit(tmp, path, *args, _original=original, _folder=attribute == "_commit_dir"):
            if path.name == name and how == "appear":
                if _folder:
                    path.mkdir()
                    (path / "theirs.txt").write_text("another run's\n")
                else:
                    path.write_bytes(b"another run's")
            elif path.name == name:
                raise OSError(errno.EACCES, "Permission denied", str(path))
            return _original(tmp, path, *args)

        setattr(outputs, attribute, commit)


def first_fill(work: Path, tmp_path: Path, folder: bool) -> tuple[list, Path, Path]:
    """Fill OUTPUT and its confidence once; return the argv that did it and the two paths."""
    suffix = "" if folder else ".png"
    out, confidence = work / f"out{suffix}", work / f"conf{suffix}"
    source = [tree(work)] if folder else one_frame(work)
    argv = ["fill", *source, out, *guided(work), "--confidence", confidence]
    result = Run(argv, work, tmp_path / "logs")
    assert result.wait() == 0, result.output
    return argv, out, confidence


@pytest.mark.parametrize("folder", [True, False], ids=["tree", "file"])
@pytest.mark.parametrize("failing", ["output", "confidence"])
@pytest.mark.parametrize("how", ["appear", "denied"])
def test_output_and_confidence_are_committed_both_or_neither(work, tmp_path, folder, failing, how):
    """A fresh OUTPUT and confidence: whichever commit fails, neither is left."""
    suffix = "" if folder else ".png"
    out, confidence = work / f"out{suffix}", work / f"conf{suffix}"
    failed = {"output": out, "confidence": confidence}[failing]
    source = [tree(work)] if folder else one_frame(work)
    argv = ["fill", *source, out, *guided(work), "--confidence", confidence]
    before = snapshot(work)
    result = Run(
        argv, work, tmp_path / "logs", setup=functools.partial(fail_commit_of, failed.name, how)
    )
    problem = "appeared while this run" if how == "appear" else "permission denied"
    assert_refused(result, 2, failed, problem)
    after = snapshot(work)
    if how == "appear":  # what appeared is someone else's: kept as it came
        assert failed.exists()
        after = without(after, failed.name)
    assert after == before
    assert temporaries(work) == []


@pytest.mark.parametrize("folder", [True, False], ids=["tree", "file"])
@pytest.mark.parametrize("failing", ["output", "confidence"])
def test_a_failed_overwrite_keeps_the_old_output_and_confidence(work, tmp_path, folder, failing):
    """--overwrite of both, one commit refused: the old OUTPUT and the old confidence stay,
    the first one put back if it was already replaced."""
    argv, out, confidence = first_fill(work, tmp_path, folder)
    # the second run fills another map into the same outputs: a replaced one would differ
    other = work / "other.png"
    if folder:
        write_png(frame_path(tree(work), "disparity", FIRST), tiny_frame_arrays(7)[1])
    else:
        write_png(other, tiny_frame_arrays(7)[1])
        argv[1] = other
    before = snapshot(work)
    failed = {"output": out, "confidence": confidence}[failing]
    setup = functools.partial(fail_commit_of, failed.name, "denied")
    result = Run([*argv, "--overwrite"], work, tmp_path / "logs", setup=setup)
    assert_refused(result, 2, failed, "permission denied; nothing was written")
    assert snapshot(work) == before
    assert temporaries(work) == []


# ----------------------------------------------- the sweep removes only its own temporaries


def test_sweep_keeps_a_live_temporary_and_removes_a_dead_ones(tmp_path):
    """In one process: flock locks conflict between open files, as between processes."""
    dead = tmp_path / f"{TMP_PREFIX}gen_1.deadbeef"
    (dead / "disparity").mkdir(parents=True)
    (dead / TMP_MARKER).write_bytes(temporary_proof(dead.name))  # a killed writer's, proven
    with atomic_dir(tmp_path / "gen_1") as live:
        (live / "a.png").write_bytes(b"a")
        with atomic_dir(tmp_path / "gen_1") as other:
            assert live.exists() and not dead.exists()
            (other / "b.png").write_bytes(b"b")
        assert live.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen_1"]
    assert [p.name for p in (tmp_path / "gen_1").iterdir()] == ["a.png"]  # the last commit


def test_a_users_folder_named_like_a_temporary_survives_a_fill(work, tmp_path):
    mine = work / "d" / f"{TMP_PREFIX}results.mydata01"
    mine.mkdir(parents=True)
    (mine / "notes.txt").write_text("data\n")
    before = snapshot(work)
    result = Run(
        ["fill", tree(work), work / "d" / "results", "--method", "nearest"], work, tmp_path
    )
    assert result.wait() == 0, result.output
    assert without(snapshot(work), os.path.join("d", "results")) == before


def test_a_users_file_named_like_a_temporary_survives_a_single_file_fill(work, tmp_path):
    folder = work / "d"
    folder.mkdir()
    mine = folder / f"{TMP_PREFIX}one.abcdefgh.png"
    mine.write_bytes(frame_path(tree(work), "disparity", FIRST).read_bytes())
    before = snapshot(work)
    argv = ["fill", one_frame(work)[0], folder / "one.png", "--method", "nearest"]
    result = Run(argv, work, tmp_path)
    assert result.wait() == 0, result.output
    assert without(snapshot(work), os.path.join("d", "one.png")) == before


def test_what_a_killed_run_left_is_still_swept(work, tmp_path):
    """The sweep's proofs: a temporary folder with its marker holding its proof (a lock or
    none), a temporary file beside its free lock holding its proof."""
    folder = work / "d"
    folder.mkdir()
    marked = folder / f"{TMP_PREFIX}results.deadbeef"
    (marked / "disparity").mkdir(parents=True)
    (marked / TMP_MARKER).write_bytes(temporary_proof(marked.name))
    (marked / "disparity" / "half.png").write_bytes(b"half a frame")
    locked = folder / f"{TMP_PREFIX}one.deadbeef.png"
    locked.write_bytes(b"half a frame")
    lock = locked.with_name(locked.name + LOCK_SUFFIX)
    lock.write_bytes(temporary_proof(lock.name))
    for out in (folder / "results", folder / "one.png"):
        source = tree(work) if out.suffix == "" else one_frame(work)[0]
        assert Run(["fill", source, out, "--method", "nearest"], work, tmp_path).wait() == 0
    assert sorted(p.name for p in folder.iterdir()) == ["one.png", "results"]
    assert not (folder / "results" / TMP_MARKER).exists()  # the marker never reaches an output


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
