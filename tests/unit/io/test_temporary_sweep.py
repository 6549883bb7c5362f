"""The temporary sweep deletes only what it can prove it made (``depthloop.io.temporaries``).

Every user entry below is named like a temporary of the output written beside it; each must
survive the write. What a killed writer left (holding its proof) must still go.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from depthloop.io.atomic import atomic_dir, atomic_file
from depthloop.io.temporaries import LOCK_SUFFIX, TMP_MARKER, TMP_PREFIX, may_sweep, temporary_proof
from tests.helpers import snapshot


def write_folder(path: Path) -> None:
    with atomic_dir(path) as tmp:
        (tmp / "a.txt").write_text("new")


def write_file(path: Path) -> None:
    with atomic_file(path) as tmp:
        tmp.write_bytes(b"new")


def others(folder: Path, written: str) -> dict[str, str]:
    return {
        key: value
        for key, value in snapshot(folder).items()
        if key != written and not key.startswith(written + os.sep)
    }


def lock_of(entry: Path) -> Path:
    return entry.with_name(entry.name + LOCK_SUFFIX)


def test_an_empty_user_folder_named_like_a_temporary_survives(tmp_path):
    (tmp_path / f"{TMP_PREFIX}results.emptyd01").mkdir()
    before = snapshot(tmp_path)
    write_folder(tmp_path / "results")
    assert others(tmp_path, "results") == before


def test_a_user_folder_holding_only_folders_survives(tmp_path):
    (tmp_path / f"{TMP_PREFIX}OUT.nestedd1" / "a" / "b").mkdir(parents=True)
    before = snapshot(tmp_path)
    write_folder(tmp_path / "OUT")
    assert others(tmp_path, "OUT") == before


def test_a_user_file_named_like_a_lock_survives(tmp_path):
    (tmp_path / f"{TMP_PREFIX}OUT.withlock.lock").write_text("my notes\n")
    before = snapshot(tmp_path)
    write_folder(tmp_path / "OUT")
    assert others(tmp_path, "OUT") == before


def test_a_user_file_with_its_own_lock_survives(tmp_path):
    mine = tmp_path / f"{TMP_PREFIX}filled.lockedd1.png"
    mine.write_bytes(b"my frame")
    lock_of(mine).write_bytes(b"")
    before = snapshot(tmp_path)
    write_file(tmp_path / "filled.png")
    assert others(tmp_path, "filled.png") == before


def test_a_copied_proof_proves_nothing(tmp_path):
    """A folder holding another temporary's marker (copied with it) is not that temporary."""
    mine = tmp_path / f"{TMP_PREFIX}OUT.copied01"
    mine.mkdir()
    (mine / TMP_MARKER).write_bytes(temporary_proof(f"{TMP_PREFIX}OUT.original"))
    (mine / "notes.txt").write_text("data\n")
    before = snapshot(tmp_path)
    write_folder(tmp_path / "OUT")
    assert others(tmp_path, "OUT") == before


def test_the_sweep_never_follows_a_link(tmp_path):
    """A link named like a temporary (to a folder holding a proof), and a lock that is a link
    to a proven lock: neither they nor what they point to are removed."""
    elsewhere = tmp_path / "elsewhere"
    target = elsewhere / "kept"
    target.mkdir(parents=True)
    linked = tmp_path / "d" / f"{TMP_PREFIX}OUT.linked01"
    linked.parent.mkdir()
    (target / TMP_MARKER).write_bytes(temporary_proof(linked.name))
    (target / "data.txt").write_text("data\n")
    linked.symlink_to(target)
    file_link = tmp_path / "d" / f"{TMP_PREFIX}one.linked01.png"
    (elsewhere / "frame.png").write_bytes(b"my frame")
    file_link.symlink_to(elsewhere / "frame.png")
    (elsewhere / "lock").write_bytes(temporary_proof(lock_of(file_link).name))
    lock_of(file_link).symlink_to(elsewhere / "lock")
    before = snapshot(tmp_path)
    write_folder(tmp_path / "d" / "OUT")
    write_file(tmp_path / "d" / "one.png")
    after = snapshot(tmp_path)
    for written in ("OUT", "one.png"):
        after = {k: v for k, v in after.items() if not k.startswith(os.path.join("d", written))}
    assert after == before


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_named_like_a_lock_is_left_and_does_not_block(tmp_path):
    pipe = tmp_path / f"{TMP_PREFIX}OUT.pipepipe.lock"
    os.mkfifo(pipe)
    write_folder(tmp_path / "OUT")
    assert pipe.exists()


def test_what_a_killed_writer_left_is_swept(tmp_path):
    """Its proofs: a folder's marker (with a lock or without), an empty folder beside its lock
    (killed before its marker), a file beside its lock."""
    marked = tmp_path / f"{TMP_PREFIX}OUT.deadbee1"
    (marked / "disparity").mkdir(parents=True)
    (marked / TMP_MARKER).write_bytes(temporary_proof(marked.name))
    (marked / "disparity" / "half.png").write_bytes(b"half")
    empty = tmp_path / f"{TMP_PREFIX}OUT.deadbee2"
    empty.mkdir()
    lock_of(empty).write_bytes(temporary_proof(lock_of(empty).name))
    half = tmp_path / f"{TMP_PREFIX}one.deadbee3.png"
    half.write_bytes(b"half")
    lock_of(half).write_bytes(temporary_proof(lock_of(half).name))
    write_folder(tmp_path / "OUT")
    write_file(tmp_path / "one.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["OUT", "one.png"]
    assert not (tmp_path / "OUT" / TMP_MARKER).exists()  # the marker never reaches an output


def test_a_live_writers_temporary_holds_its_proof(tmp_path):
    with atomic_dir(tmp_path / "OUT") as tmp:
        assert (tmp / TMP_MARKER).read_bytes() == temporary_proof(tmp.name)
        assert lock_of(tmp).read_bytes() == temporary_proof(lock_of(tmp).name)
        write_folder(tmp_path / "OUT")  # another write meanwhile leaves it
        assert tmp.is_dir()


# ------------------------------- a file that changed while a replacing run was writing it


def test_a_replacing_write_keeps_a_users_file_that_appeared_meanwhile(tmp_path):
    """--overwrite of a depthloop PNG: a user's file put there during the run is kept, the
    run fails and leaves no temporary (as a folder without its marker is kept)."""
    import numpy as np

    from depthloop.errors import DepthloopError
    from depthloop.io.atomic import atomic_files
    from depthloop.io.cityscapes import write_png

    out = tmp_path / "filled.png"
    write_png(out, np.ones((4, 4), np.uint16))  # what an earlier fill wrote
    with pytest.raises(DepthloopError, match="filled.png: is no longer a 16-bit single-channel"):
        with atomic_files([out], replace=True, marker=True) as (tmp,):
            write_png(tmp, np.full((4, 4), 7, np.uint16))
            out.write_text("my notes, saved under the output's name meanwhile\n")
    assert out.read_text().startswith("my notes")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["filled.png"]


def test_a_replacing_write_replaces_what_depthloop_wrote(tmp_path):
    import numpy as np

    from depthloop.io.atomic import atomic_files
    from depthloop.io.cityscapes import read_disparity, write_png

    out = tmp_path / "filled.png"
    write_png(out, np.ones((4, 4), np.uint16))
    with atomic_files([out], replace=True, marker=True) as (tmp,):
        write_png(tmp, np.full((4, 4), 7, np.uint16))
    assert (read_disparity(out) == 7).all()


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
