"""What an OUTPUT of the command (fill, predict, export-onnx) may be and replace: it refuses an
output that is empty, is or holds the working folder (also given as ..), is, holds or lies inside
an input (also through a link in the input tree), is a symbolic link or lies under a file, and
--overwrite replaces only what depthloop wrote (a folder holding its marker, a file that looks
like one it writes, an ONNX model it exported). A refused run writes nothing: the user's folder is
snapshotted before and after.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from depthloop.io.cityscapes import Frame, frame_path
from depthloop.io.guards import MARKER
from tests.helpers import (
    CASE_TIMEOUT_S,
    INPUT,
    ForkedRun,
    assert_refused,
    forkserver,
    model,
    one_disparity,
    refuse_case,
    snapshot,
    tree,
)

FORKSERVER = forkserver(["depthloop.cli", "depthloop.network.export", "tests.helpers"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ----------------------------------------- OUTPUT is the working folder, an input or a link


def test_empty_output_is_refused_before_anything_runs(work, tmp_path):
    before = snapshot(work)
    result = Run(["fill", tree(work), "", "--model", model(work), "--overwrite"], work, tmp_path)
    assert result.wait() == 2
    assert "argument OUTPUT: empty path (an unset shell variable?)" in result.last_line
    assert snapshot(work) == before


@pytest.mark.parametrize("command", ["fill", "predict"])
@pytest.mark.parametrize("where", [".", "cwd", "parent of cwd"])
def test_output_that_is_or_holds_the_working_folder_is_refused(work, tmp_path, command, where):
    cwd = work / "scripts"
    cwd.mkdir()
    (cwd / "run.sh").write_text("depthloop fill ...\n")
    output = {".": Path("."), "cwd": cwd, "parent of cwd": work}[where]
    flag = ["--model", model(work)] if command == "fill" else ["--loop-model", model(work, "unet")]
    argv = [command, tree(work), output, *flag, "--overwrite"]
    refuse_case(work, tmp_path, argv, output, "the working folder", cwd=cwd)


@pytest.mark.parametrize("what", ["model", "rgb"])
def test_output_holding_a_model_or_rgb_file_is_refused(work, tmp_path, what):
    disparity = one_disparity(work)
    rgb = frame_path(tree(work), "leftImg8bit", Frame("test", "city1", 0, 0))
    if what == "model":
        output = work / "models"
        argv = ["fill", tree(work), output, "--model", model(work), "--overwrite"]
    else:
        output = rgb.parent
        argv = ["fill", disparity, output, "--model", model(work, "completion_rgb")]
        argv += ["--rgb", rgb, "--overwrite"]
    refuse_case(work, tmp_path, argv, output, "is, holds or lies inside the input")


def test_output_symlink_with_overwrite_is_refused_before_the_run(work, tmp_path):
    target = work / "filled"
    assert Run(["fill", tree(work), target, "--model", model(work)], work, tmp_path).wait() == 0
    link = work / "link"
    link.symlink_to(target)
    argv = ["fill", tree(work), link, "--model", model(work), "--overwrite"]
    refuse_case(work, tmp_path, argv, link, "is a symbolic link to")


def test_output_whose_parent_is_a_file_is_refused(work, tmp_path):
    output = work / "notes.txt" / "filled"
    argv = ["fill", tree(work), output, "--model", model(work)]
    refuse_case(work, tmp_path, argv, output, f"{work / 'notes.txt'} is a file, not a folder")


def test_output_reached_by_dotdot_from_inside_it_is_refused_before_any_work(work, tmp_path):
    """Before: every frame was filled, then a traceback (OSError EBUSY)."""
    out = work / "out"
    assert Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path).wait() == 0
    argv = ["fill", tree(work), "..", "--method", "nearest", "--overwrite"]
    result = refuse_case(work, tmp_path, argv, "..", "the working folder", cwd=out / "disparity")
    assert "frame/s" not in result.output and "%|" not in result.output  # no progress: no work


def test_output_through_a_missing_folder_and_dotdot_creates_no_folder(work, tmp_path):
    argv = ["fill", tree(work), "typo/../out", "--method", "nearest"]
    result = Run(argv, work, tmp_path)
    assert result.wait() == 0, result.output
    assert len(list((work / "out").rglob("*_disparity.png"))) == 4
    assert not (work / "typo").exists()


def test_input_reached_through_a_link_inside_the_tree_is_guarded(work, tmp_path):
    out = work / "out"
    assert Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path).wait() == 0
    linked = work / "t"
    linked.mkdir()
    (linked / "leftImg8bit").symlink_to("../cityscapes/leftImg8bit")
    (linked / "disparity").symlink_to("../out/disparity")
    argv = ["fill", linked, out, "--method", "nearest", "--overwrite"]
    result = refuse_case(work, tmp_path, argv, out, f"{INPUT} {linked} (reached as")
    assert str(out / "disparity") in result.last_line


def test_predict_refuses_an_output_its_input_tree_links_into(work, tmp_path):
    out = work / "predicted"
    argv = ["predict", tree(work), out, "--loop-model", model(work, "unet")]
    assert Run(argv, work, tmp_path).wait() == 0
    (tree(work) / "leftImg8bit" / "extra").symlink_to(out)
    refuse_case(work, tmp_path, [*argv, "--overwrite"], out, f"{INPUT} {tree(work)} (reached as")


# ------------------------------------------------- --overwrite replaces only its own output


def test_overwrite_refuses_a_folder_depthloop_did_not_write(work, tmp_path):
    mine = work / "results"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me\n")
    argv = ["fill", tree(work), mine, "--model", model(work), "--overwrite"]
    refuse_case(work, tmp_path, argv, mine, f"was not written by depthloop (no {MARKER} file")


def test_overwrite_replaces_a_folder_depthloop_wrote(work, tmp_path):
    out = work / "filled"
    assert Run(["fill", tree(work), out, "--model", model(work)], work, tmp_path).wait() == 0
    assert (out / MARKER).is_file()
    (out / "disparity" / "extra.png").write_bytes(b"old")
    again = Run(["fill", tree(work), out, "--model", model(work), "--overwrite"], work, tmp_path)
    assert again.wait() == 0, again.output
    assert not (out / "disparity" / "extra.png").exists()
    assert len(list(out.rglob("*_disparity.png"))) == 4


def test_overwrite_refuses_a_single_file_depthloop_could_not_have_written(work, tmp_path):
    out = work / "result.png"
    out.write_text("my own notes, named .png by mistake\n")
    argv = ["fill", one_disparity(work), out, "--method", "nearest", "--overwrite"]
    refuse_case(work, tmp_path, argv, out, "is not a 16-bit single-channel PNG")


def test_overwrite_replaces_a_single_file_depthloop_wrote(work, tmp_path):
    out = work / "result.png"
    argv = ["fill", one_disparity(work), out, "--method", "nearest"]
    assert Run(argv, work, tmp_path).wait() == 0
    first = out.read_bytes()
    out.write_bytes(first)  # same bytes, new inode: replaced below
    again = Run([*argv, "--overwrite"], work, tmp_path)
    assert again.wait() == 0, again.output
    assert out.read_bytes() == first


# ------------------------------------------------------------------------------ export-onnx


@pytest.mark.parametrize("onto", ["folder", "checkpoint"])
def test_export_onnx_onto_a_folder_or_a_checkpoint_is_refused(work, tmp_path, onto):
    output = {"folder": work / "models", "checkpoint": model(work, "unet")}[onto]
    problem = {"folder": "is a folder", "checkpoint": "must be a .onnx file"}[onto]
    argv = ["export-onnx", model(work), output, "--overwrite"]
    refuse_case(work, tmp_path, argv, output, problem)


def test_export_onnx_overwrite_refuses_a_file_that_is_not_onnx(work, tmp_path):
    out = work / "model.onnx"
    out.write_text("not a model\n")
    argv = ["export-onnx", model(work), out, "--overwrite"]
    refuse_case(work, tmp_path, argv, out, "is not an ONNX model")


def foreign_onnx(path: Path) -> Path:
    """A valid ONNX model depthloop did not export (no export metadata)."""
    import onnx
    from onnx import TensorProto, helper

    node = helper.make_node("Identity", ["x"], ["y"])
    graph = helper.make_graph(
        [node],
        "theirs",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])],
    )
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    return path


@pytest.mark.parametrize("content", ["first byte 0x08", "someone's model"])
def test_export_onnx_overwrite_replaces_only_what_it_exported(work, tmp_path, content):
    out = work / "notes.onnx"
    if content == "first byte 0x08":
        out.write_bytes(b"\x08my notes")
    else:
        foreign_onnx(out)
    before = snapshot(work)
    argv = ["export-onnx", work / "models" / "completion.pt", out, "--overwrite"]
    assert_refused(Run(argv, work, tmp_path), 2, out, "is not an ONNX model depthloop exported")
    assert snapshot(work) == before


def test_export_onnx_overwrite_replaces_its_own_model(work, tmp_path):
    out = work / "model.onnx"
    argv = ["export-onnx", model(work), out]
    assert Run(argv, work, tmp_path).wait() == 0
    again = Run([*argv, "--overwrite"], work, tmp_path)
    assert again.wait() == 0, again.output
