"""Messages that name the fix: a pipe as input, a folder named like a PNG, a full disk under
the confidence only, a negative shard, a fractional count, a level without a confidence, a
truncated user checkpoint."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

import depthloop.io.cityscapes as cityscapes
from depthloop.command.fill import fill_tree
from depthloop.errors import DepthloopError
from tests.helpers import run_cli, tiny_confidence_table, tiny_loop_checkpoint, write_tiny_tree


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("messages") / "tree"
    write_tiny_tree(root, {"test": 1})
    return root


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_as_input_is_named_as_one(tmp_path, capsys):
    pipe = tmp_path / "map.png"
    os.mkfifo(pipe)
    assert run_cli(["fill", pipe, tmp_path / "out.png", "--method", "background"]) == 2
    err = capsys.readouterr().err
    assert f"{pipe}: is not a regular file (a pipe, a FIFO or a device?)" in err
    assert "missing" not in err


@pytest.mark.parametrize("views", [True, False])
def test_a_folder_named_like_a_png_is_named_as_a_folder(tmp_path, capsys, views):
    folder = tmp_path / "map.png"
    folder.mkdir()
    argv = ["fill", folder, tmp_path / "out.png"]
    if views:
        (tmp_path / "l.png").write_bytes(b"")
        argv += ["--rgb", tmp_path / "l.png", "--right", tmp_path / "l.png"]
    assert run_cli(argv) == 2
    err = capsys.readouterr().err
    assert f"{folder}: is a folder, not a PNG file, and holds no tree depthloop reads" in err
    assert "data.root" not in err and "does not read RGB" not in err


def test_a_full_disk_under_the_confidence_only_names_the_confidence(tree, tmp_path, monkeypatch):
    """The write of a confidence PNG fails (ENOSPC, no file name, as a full disk's write
    does): the error names CONFIDENCE, not OUTPUT, and neither is written."""
    real_open = open

    class FullDisk:
        def __init__(self, file):
            self.file = file

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.file.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    def fake_open(path, mode="r", *args, **kwargs):
        file = real_open(path, mode, *args, **kwargs)
        return FullDisk(file) if "w" in mode and ".tmp-conf." in str(path) else file

    monkeypatch.setattr(cityscapes, "open", fake_open, raising=False)
    table = tiny_confidence_table(tmp_path / "t.json")
    out, conf = tmp_path / "out", tmp_path / "conf"
    with pytest.raises(DepthloopError) as error:
        fill_tree(
            tree,
            out,
            method="background",
            confidence=conf,
            confidence_table=table,
            confidence_level=1.0,
        )
    assert str(error.value).startswith(f"{conf}: could not be written: no space left on device")
    assert not out.exists() and not conf.exists()


def test_a_negative_shard_gets_the_shards_own_message(tree, tmp_path, capsys):
    assert run_cli(["fill", tree, tmp_path / "out", "--shard", "-1/2"]) == 2
    err = capsys.readouterr().err
    assert "--shard -1/2: give I/N with 0 <= I < N" in err
    assert "expected one argument" not in err


def test_a_fractional_count_is_named(tmp_path, capsys):
    assert run_cli(["export-onnx", tmp_path / "m.pt", tmp_path / "m.onnx", "--width", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "argument --width: must be a positive integer, got '1.5'" in err
    assert "invalid _positive value" not in err


def test_a_confidence_level_without_a_confidence_is_refused(tree, tmp_path, capsys):
    assert run_cli(["fill", tree, tmp_path / "out", "--confidence-level", "2"]) == 2
    err = capsys.readouterr().err
    assert "--confidence-level states the level of the confidence --confidence writes" in err
    assert not (tmp_path / "out").exists()


def test_a_truncated_user_checkpoint_is_not_sent_to_a_train_stage(tree, tmp_path, capsys):
    whole = tiny_loop_checkpoint(tmp_path / "whole.pt").read_bytes()
    cut = tmp_path / "mine.pt"
    cut.write_bytes(whole[: len(whole) // 2])
    assert run_cli(["fill", tree, tmp_path / "out", "--loop-model", cut]) == 2
    err = capsys.readouterr().err
    assert f"{cut}: not a loadable weights-only checkpoint" in err
    assert "must not be trusted" in err and "give a checkpoint depthloop wrote" in err
    assert "re-run its train stage" not in err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_as_a_view_is_named_as_one_and_never_blocks(tmp_path, capsys):
    """A FIFO with no writer would block a read forever: it is refused before any read."""
    from tests.helpers import tiny_frame_arrays

    rgb, measured, _ = tiny_frame_arrays(0)
    cityscapes.write_png(tmp_path / "map.png", measured)
    cityscapes.write_png(tmp_path / "left.png", rgb)
    pipe = tmp_path / "right.png"
    os.mkfifo(pipe)
    argv = ["fill", tmp_path / "map.png", tmp_path / "out.png", "--rgb", tmp_path / "left.png"]
    assert run_cli([*argv, "--right", pipe]) == 2
    assert f"{pipe}: is not a regular file" in capsys.readouterr().err
    assert not (tmp_path / "out.png").exists()
