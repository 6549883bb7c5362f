"""Atomic outputs (``depthloop.io.atomic``), in this process on tmp_path: ``atomic_file`` and
``atomic_dir`` write complete or nothing (an exception leaves no output, temporary, lock or
created parent), replace or keep an output that appeared meanwhile (the error names it), write
``MARKER`` when asked; ``atomic_dirs`` / ``atomic_files`` undo an earlier commit when a later one
fails, also with the two-rename fallback where ``_exchange`` cannot swap; ``write_json`` writes
strict JSON (NaN and inf as null); outputs committed together are all new or all as they were.
The sweep's rule and cases are test_temporary_sweep.py's."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest

import depthloop.io.atomic as atomic
from depthloop.errors import DepthloopError
from depthloop.io.atomic import (
    MARKER_TEXT,
    atomic_dir,
    atomic_dirs,
    atomic_file,
    atomic_files,
    write_json,
    write_text,
)
from depthloop.io.guards import MARKER
from depthloop.io.temporaries import TMP_MARKER, TMP_PREFIX


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


class Failed(Exception):
    """The writer's own failure, raised inside the block."""


# ------------------------------------------------------------------- complete or nothing


def test_atomic_dir_writes_into_a_marked_temporary_beside_the_output(tmp_path):
    out = tmp_path / "gen_1"
    with atomic_dir(out) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(f"{TMP_PREFIX}gen_1.")
        assert (tmp / TMP_MARKER).is_file() and not out.exists()
        (tmp / "a.png").write_bytes(b"a")
    assert names(tmp_path) == ["gen_1"]  # no temporary, no lock
    assert names(out) == ["a.png"]  # the temporary's marker never reaches the output


def test_atomic_file_writes_into_an_empty_temporary_beside_the_output(tmp_path):
    out = tmp_path / "iter_1.tsv"
    with atomic_file(out) as tmp:
        assert tmp.parent == tmp_path and tmp.read_bytes() == b"" and not out.exists()
        assert tmp.name.startswith(f"{TMP_PREFIX}iter_1.") and tmp.suffix == ".tsv"
        tmp.write_text("epoch\tloss\n")
    assert names(tmp_path) == ["iter_1.tsv"]
    assert out.read_text() == "epoch\tloss\n"


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_an_exception_in_the_block_leaves_nothing_and_removes_created_parents(tmp_path, kind):
    out = tmp_path / "a" / "b" / ("out" if kind == "folder" else "out.json")
    with pytest.raises(Failed):
        with atomic_dir(out) if kind == "folder" else atomic_file(out) as tmp:
            assert tmp.parent == out.parent  # the missing parents were created for it
            if kind == "folder":
                (tmp / "half.png").write_bytes(b"half")
            else:
                tmp.write_text("{")
            raise Failed
    assert names(tmp_path) == []


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_an_exception_keeps_the_old_output(tmp_path, kind):
    out = tmp_path / ("out" if kind == "folder" else "out.json")
    if kind == "folder":
        out.mkdir()
        (out / "old.png").write_bytes(b"old")
    else:
        out.write_text("old")
    with pytest.raises(Failed):
        with atomic_dir(out) if kind == "folder" else atomic_file(out) as tmp:
            (tmp / "new.png").write_bytes(b"new") if kind == "folder" else tmp.write_text("new")
            raise Failed
    assert names(tmp_path) == [out.name]
    assert (
        (out / "old.png").read_bytes() == b"old" if kind == "folder" else out.read_text() == "old"
    )


def test_a_write_error_inside_names_the_output_not_the_temporary(tmp_path):
    out = tmp_path / "filled"
    with pytest.raises(DepthloopError) as raised:
        with atomic_dir(out) as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "a.png"))
    message = str(raised.value)
    assert message.startswith(f"{out}: could not be written: no space left on device; nothing")
    assert TMP_PREFIX not in message
    assert names(tmp_path) == []


def test_an_output_under_a_file_or_of_the_other_kind_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    with pytest.raises(DepthloopError, match="notes.txt is a file, not a folder"):
        with atomic_file(tmp_path / "notes.txt" / "out.png"):
            pass
    with pytest.raises(DepthloopError, match="notes.txt: is a file; give the path of a folder"):
        with atomic_dir(tmp_path / "notes.txt"):
            pass
    assert names(tmp_path) == ["notes.txt"]


# ------------------------------------------------------------------ replace or keep


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_without_replace_an_output_that_appeared_meanwhile_is_kept(tmp_path, kind):
    out = tmp_path / ("out" if kind == "folder" else "out.png")
    with pytest.raises(DepthloopError, match=f"^{out}: appeared while this run was writing it"):
        with (
            atomic_dir(out, replace=False)
            if kind == "folder"
            else atomic_file(out, replace=False) as tmp
        ):
            if kind == "folder":
                (tmp / "mine.png").write_bytes(b"this run's")
                out.mkdir()
                (out / "theirs.txt").write_text("another run's")
            else:
                tmp.write_bytes(b"this run's")
                out.write_bytes(b"another run's")
    assert names(tmp_path) == [out.name]
    if kind == "folder":
        assert names(out) == ["theirs.txt"]
    else:
        assert out.read_bytes() == b"another run's"


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_replace_puts_the_new_output_in_place_of_the_old(tmp_path, kind):
    out = tmp_path / ("out" if kind == "folder" else "out.png")
    if kind == "folder":
        out.mkdir()
        (out / "old.png").write_bytes(b"old")
    else:
        out.write_bytes(b"old")
    with atomic_dir(out) if kind == "folder" else atomic_file(out) as tmp:
        (tmp / "new.png").write_bytes(b"new") if kind == "folder" else tmp.write_bytes(b"new")
    assert names(tmp_path) == [out.name]  # the old one went with the temporary
    assert names(out) == ["new.png"] if kind == "folder" else out.read_bytes() == b"new"


def test_the_marker_is_written_when_asked_and_guards_the_replace(tmp_path):
    out = tmp_path / "filled"
    with atomic_dir(out) as tmp:
        (tmp / "a.png").write_bytes(b"a")
    assert not (out / MARKER).exists()
    with pytest.raises(DepthloopError, match="filled: is no longer a folder depthloop wrote"):
        with atomic_dir(out, marker=True) as tmp:
            (tmp / "b.png").write_bytes(b"b")
    assert names(out) == ["a.png"]  # a folder without the marker is kept
    (out / MARKER).write_text(MARKER_TEXT)
    with atomic_dir(out, marker=True) as tmp:
        (tmp / "b.png").write_bytes(b"b")
    assert names(out) == [MARKER, "b.png"]
    assert (out / MARKER).read_text() == MARKER_TEXT
    assert names(tmp_path) == ["filled"]


# -------------------------------------------------------------- several outputs together


def test_fresh_folders_committed_together_undo_the_first_when_the_second_appeared(tmp_path):
    first, second = tmp_path / "out", tmp_path / "confidence"
    with pytest.raises(DepthloopError, match=f"^{second}: appeared while this run"):
        with atomic_dirs([first, second], replace=False) as temporaries:
            for tmp in temporaries:
                (tmp / "new.png").write_bytes(b"new")
            second.mkdir()
            (second / "theirs.txt").write_text("another run's")
    assert names(tmp_path) == ["confidence"]  # the first commit undone, no temporary left
    assert names(second) == ["theirs.txt"]


def test_fresh_files_committed_together_undo_the_first_when_the_second_appeared(tmp_path):
    first, second = tmp_path / "out.png", tmp_path / "confidence.png"
    with pytest.raises(DepthloopError, match=f"^{second}: appeared while this run"):
        with atomic_files([first, second], replace=False) as temporaries:
            for tmp in temporaries:
                tmp.write_bytes(b"new")
            second.write_bytes(b"another run's")
    assert names(tmp_path) == ["confidence.png"]
    assert second.read_bytes() == b"another run's"


def _fail_commit_of(monkeypatch, name: str) -> None:
    """The commit of the output named ``name`` is refused (EACCES)."""
    for attribute in ("_commit_dir", "_commit_file"):
        original = getattr(atomic, attribute)

        def commit(tmp, path, *args, _original=original):
            if path.name == name:
                raise OSError(errno.EACCES, "Permission denied", str(path))
            return _original(tmp, path, *args)

        monkeypatch.setattr(atomic, attribute, commit)


@pytest.mark.parametrize("failing", ["a", "b"])
def test_folders_committed_together_are_all_new_or_all_as_they_were(tmp_path, monkeypatch, failing):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "old.txt").write_text(f"old {name}")
    _fail_commit_of(monkeypatch, failing)
    with pytest.raises(DepthloopError, match=f"{failing}: could not be written: permission"):
        with atomic_dirs([tmp_path / "a", tmp_path / "b"]) as temporaries:
            assert all((tmp / TMP_MARKER).is_file() for tmp in temporaries)
            for tmp in temporaries:
                (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]  # no temporary left
    for name in ("a", "b"):
        assert [p.name for p in (tmp_path / name).iterdir()] == ["old.txt"]
    monkeypatch.undo()
    with atomic_dirs([tmp_path / "a", tmp_path / "b"]) as temporaries:
        for tmp in temporaries:
            (tmp / "new.txt").write_text("new")
    for name in ("a", "b"):  # committed: the new folders, without the temporary's marker
        assert [p.name for p in (tmp_path / name).iterdir()] == ["new.txt"]


@pytest.mark.parametrize("existing", [True, False])
def test_files_committed_together_are_all_new_or_all_as_they_were(tmp_path, monkeypatch, existing):
    paths = [tmp_path / "a.png", tmp_path / "b.png"]
    if existing:
        for path in paths:
            path.write_text(f"old {path.name}")
    _fail_commit_of(monkeypatch, "b.png")
    with pytest.raises(DepthloopError, match="b.png: could not be written"):
        with atomic_files(paths) as temporaries:
            for tmp in temporaries:
                tmp.write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == (["a.png", "b.png"] if existing else [])
    for path in paths if existing else []:
        assert path.read_text() == f"old {path.name}"


# ------------------------------------------------ the two renames where there is no exchange


@pytest.fixture
def no_exchange(monkeypatch) -> list[tuple[Path, Path]]:
    """An OS without ``renameat2``: ``_exchange`` cannot swap; the calls it got."""
    calls: list[tuple[Path, Path]] = []

    def exchange(tmp: Path, path: Path) -> bool:
        calls.append((tmp, path))
        return False

    monkeypatch.setattr(atomic, "_exchange", exchange)
    return calls


def test_a_folder_is_replaced_in_two_renames_without_an_exchange(tmp_path, no_exchange):
    out = tmp_path / "gen_1"
    out.mkdir()
    (out / "old.png").write_bytes(b"old")
    with atomic_dir(out) as tmp:
        (tmp / "new.png").write_bytes(b"new")
    assert [path for _, path in no_exchange] == [out]
    assert names(out) == ["new.png"]
    assert names(tmp_path) == ["gen_1"]  # neither the temporary nor the old one (.old) left


def test_a_file_is_replaced_without_an_exchange(tmp_path, no_exchange):
    out = tmp_path / "iter_1.json"
    out.write_text("old")
    with atomic_file(out) as tmp:
        tmp.write_text("new")
    assert no_exchange and out.read_text() == "new"
    assert names(tmp_path) == ["iter_1.json"]


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_a_failed_later_commit_undoes_the_earlier_without_an_exchange(
    tmp_path, monkeypatch, no_exchange, kind
):
    """The first output replaced in two renames (a folder) or over a hard-linked backup (a
    file), then the second commit refused: the first one is put back as it was."""
    paths = [tmp_path / "a", tmp_path / "b"] if kind == "folder" else [tmp_path / "a.png"]
    if kind == "file":
        paths.append(tmp_path / "b.png")
    for path in paths:
        if kind == "folder":
            path.mkdir()
            (path / "old.txt").write_text(f"old {path.name}")
        else:
            path.write_text(f"old {path.name}")
    _fail_commit_of(monkeypatch, paths[1].name)
    together = atomic_dirs(paths) if kind == "folder" else atomic_files(paths)
    with pytest.raises(DepthloopError, match=f"{paths[1].name}: could not be written: perm"):
        with together as temporaries:
            for tmp in temporaries:
                (tmp / "new.txt").write_text("new") if kind == "folder" else tmp.write_text("new")
    assert no_exchange  # the first commit went through the fallback
    assert names(tmp_path) == [path.name for path in paths]
    for path in paths:
        if kind == "folder":
            assert names(path) == ["old.txt"]
            assert (path / "old.txt").read_text() == f"old {path.name}"
        else:
            assert path.read_text() == f"old {path.name}"


# -------------------------------------------------------------------------------- writers


def test_write_json_writes_strict_json_with_nan_and_inf_as_null(tmp_path):
    out = tmp_path / "metrics.json"
    data = {"mae": float("nan"), "rows": [1.5, float("inf"), (float("-inf"), 2)], "n": {"k": 3}}
    write_json(out, data)
    text = out.read_text()
    assert text.endswith("}\n") and "NaN" not in text and "Infinity" not in text

    def refuse(constant: str) -> None:
        raise AssertionError(f"not strict JSON: {constant}")

    assert json.loads(text, parse_constant=refuse) == {
        "mae": None,
        "rows": [1.5, None, [None, 2]],
        "n": {"k": 3},
    }
    assert list(json.loads(text)) == ["mae", "rows", "n"]  # the caller's order, not sorted
    assert names(tmp_path) == ["metrics.json"]


def test_write_text_replaces_atomically(tmp_path):
    out = tmp_path / "log.tsv"
    write_text(out, "old\n")
    write_text(out, "new\n")
    assert out.read_text() == "new\n" and names(tmp_path) == ["log.tsv"]
