"""The sweep's rule (``depthloop.io.temporaries``) and the joint commit of several outputs
(``depthloop.io.atomic``)."""

from __future__ import annotations

import errno

import pytest

import depthloop.io.atomic as outputs
from depthloop.errors import DepthloopError
from depthloop.io.atomic import atomic_dirs, atomic_files
from depthloop.io.temporaries import TMP_MARKER, may_sweep


@pytest.mark.parametrize(
    ("is_dir", "beside_lock", "proven", "empty", "swept", "why"),
    [
        (False, True, False, False, True, "a file beside its proven free lock: a killed writer's"),
        (False, False, False, False, False, "a bare .tmp-NAME.XXXXXXXX.png: may be anyone's"),
        (True, True, True, False, True, "a folder holding its proof"),
        (True, False, True, False, True, "its proof proves it without a lock"),
        (True, True, False, True, True, "empty beside its proven lock: killed before its marker"),
        (True, False, False, True, False, "a user's empty .tmp-results.emptyd01/"),
        (True, False, False, False, False, "a user's .tmp-results.mydata01/notes.txt"),
        (True, True, False, False, False, "entries but no proof, even beside a proven free lock"),
    ],
)
def test_the_sweep_removes_only_provable_temporaries(
    is_dir, beside_lock, proven, empty, swept, why
):
    assert may_sweep(is_dir, beside_lock, proven, empty) == swept, why


def _fail_commit_of(monkeypatch, name: str) -> None:
    """The rename committing the output named ``name`` is refused (EACCES)."""
    for attribute in ("_commit_dir", "_commit_file"):
        original = getattr(outputs, attribute)

        def commit(tmp, path, *args, _original=original):
            if path.name == name:
                raise OSError(errno.EACCES, "Permission denied", str(path))
            return _original(tmp, path, *args)

        monkeypatch.setattr(outputs, attribute, commit)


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
