"""What an output may replace (``depthloop.io.guards``), in this process on tmp_path:
``check_output`` (the command's outputs) against the inputs (through links in their trees too),
the protected folders, an existing output without --overwrite, a folder without ``MARKER``, a
file that does not look like one depthloop writes (the ``WRITTEN_FILES`` sniffers), a link, the
suffix and folder-vs-file; ``check_stage_outputs`` (a stage's outputs) against each other, stray
entries and suffixes; and ``normalised``. Every refusal comes before anything is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import depthloop.io.guards
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import write_png
from depthloop.io.guards import (
    MARKER,
    WRITTEN_FILES,
    check_output,
    check_stage_outputs,
    input_locations,
    normalised,
)

INPUT = "is, holds or lies inside the input"


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def written_folder(path: Path) -> Path:
    """A folder as the depthloop command leaves it: holding ``MARKER``."""
    path.mkdir(parents=True)
    (path / MARKER).write_text("written by the depthloop command\n")
    (path / "a.png").write_bytes(b"x")
    return path


@pytest.fixture
def source(tmp_path) -> Path:
    """An input tree: a folder holding one map."""
    root = tmp_path / "in"
    root.mkdir()
    write_png(root / "map.png", np.ones((2, 3), np.uint16))
    return root


# ------------------------------------------------------------------- outputs over inputs


@pytest.mark.parametrize("where", ["is", "holds", "lies inside", "is the file"])
def test_an_output_over_an_input_is_refused(tmp_path, source, where):
    output = {
        "is": source,
        "holds": tmp_path,
        "lies inside": source / "out",
        "is the file": source / "map.png",
    }[where]
    before = listing(tmp_path)
    with pytest.raises(DepthloopError, match=f"{INPUT} {source}; write somewhere else"):
        check_output(output, [None, source], overwrite=True, folder=where != "is the file")
    assert listing(tmp_path) == before


def test_an_output_reached_through_a_link_inside_the_input_tree_is_refused(tmp_path, source):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (source / "deeper").mkdir()
    (source / "deeper" / "link").symlink_to(elsewhere)
    assert input_locations(source) == {source.resolve(), elsewhere.resolve()}
    reached = f"{INPUT} {source} \\(reached as {elsewhere}\\)"
    with pytest.raises(DepthloopError, match=reached):
        check_output(elsewhere / "out", [source], overwrite=False, folder=True)
    assert listing(elsewhere) == []


def test_an_output_beside_the_inputs_passes_and_nothing_is_created(tmp_path, source):
    check_output(tmp_path / "new" / "out", [None, source], overwrite=False, folder=True)
    check_output(tmp_path / "one.png", [source / "map.png"], overwrite=False, folder=False)
    assert listing(tmp_path) == ["in", "in/map.png"]


# ------------------------------------------------------------------------ protected folders


@pytest.mark.parametrize("folder", ["working", "home", "code"])
def test_an_output_that_is_or_holds_a_protected_folder_is_refused(tmp_path, monkeypatch, folder):
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    code = Path(depthloop.io.guards.__file__).resolve().parents[2]
    protected = {"working": work, "home": home, "code": code}[folder]
    outputs = [protected, protected.parent] if folder == "working" else [protected]
    for output in outputs:
        with pytest.raises(DepthloopError, match=f"is or holds {protected} \\(the working"):
            check_output(output, [], overwrite=True, folder=True)
    if folder == "working":
        with pytest.raises(DepthloopError, match="^\\.: is or holds"):
            check_output(Path("."), [], overwrite=True, folder=True)
    assert listing(work) == [] and listing(home) == []


# ----------------------------------------------------------------------- existing outputs


@pytest.mark.parametrize("folder", [True, False])
def test_an_existing_output_needs_overwrite(tmp_path, folder):
    out = written_folder(tmp_path / "out") if folder else tmp_path / "out.png"
    if not folder:
        write_png(out, np.ones((2, 2), np.uint16))
    with pytest.raises(DepthloopError, match=f"{out}: exists; pass --overwrite to replace it"):
        check_output(out, [], overwrite=False, folder=folder)
    check_output(out, [], overwrite=True, folder=folder)  # depthloop's own: replaced


def test_overwrite_refuses_a_folder_without_the_marker(tmp_path):
    mine = tmp_path / "results"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me\n")
    with pytest.raises(DepthloopError, match=f"was not written by depthloop \\(no {MARKER} file"):
        check_output(mine, [], overwrite=True, folder=True)
    (mine / MARKER).mkdir()  # a folder named like the marker is no marker
    with pytest.raises(DepthloopError, match="was not written by depthloop"):
        check_output(mine, [], overwrite=True, folder=True)
    assert (mine / "notes.txt").read_text() == "keep me\n"


def _grey16(path: Path) -> None:
    write_png(path, np.ones((3, 4), np.uint16))


def _grey8(path: Path) -> None:
    write_png(path, np.ones((3, 4), np.uint8))


def _rgb16(path: Path) -> None:
    write_png(path, np.ones((3, 4, 3), np.uint16))


def _text(path: Path) -> None:
    path.write_text("a user's notes, named like a map\n")


def _grey_pfm(path: Path) -> None:
    path.write_bytes(b"Pf\n4 3\n-1.0\n" + np.zeros(12, "<f4").tobytes())


def _colour_pfm(path: Path) -> None:
    path.write_bytes(b"PF\n4 3\n-1.0\n" + np.zeros(36, "<f4").tobytes())


def _float_npy(path: Path) -> None:
    np.save(path, np.zeros((3, 4), np.float32))


def _int_npy(path: Path) -> None:
    np.save(path, np.zeros((3, 4), np.int64))


def _cube_npy(path: Path) -> None:
    np.save(path, np.zeros((2, 3, 4), np.float32))


def _pickled_npy(path: Path) -> None:
    np.save(path, np.array([{"a": 1}], dtype=object), allow_pickle=True)


@pytest.mark.parametrize(
    ("suffix", "write", "replaced"),
    [
        (".png", _grey16, True),
        (".png", _grey8, False),
        (".png", _rgb16, False),
        (".png", _text, False),
        (".pfm", _grey_pfm, True),
        (".pfm", _colour_pfm, False),
        (".pfm", _text, False),
        (".npy", _float_npy, True),
        (".npy", _int_npy, False),
        (".npy", _cube_npy, False),
        (".npy", _pickled_npy, False),
        (".onnx", _text, False),
    ],
    ids=lambda value: getattr(value, "__name__", str(value)).lstrip("_"),
)
def test_overwrite_replaces_only_a_file_that_looks_like_one_depthloop_writes(
    tmp_path, suffix, write, replaced
):
    out = tmp_path / f"out{suffix}"
    write(out)
    before = out.read_bytes()
    if replaced:
        check_output(out, [], overwrite=True, folder=False, suffix=suffix)
    else:
        kind = WRITTEN_FILES[suffix][1]
        with pytest.raises(DepthloopError, match=f"{out}: is not {kind} \\(what depthloop"):
            check_output(out, [], overwrite=True, folder=False, suffix=suffix)
    assert out.read_bytes() == before


def test_a_file_of_a_suffix_depthloop_does_not_sniff_is_replaced(tmp_path):
    out = tmp_path / "scores.json"
    out.write_text("{}")
    check_output(out, [], overwrite=True, folder=False)


@pytest.mark.parametrize("folder", [True, False])
def test_an_output_that_is_a_symbolic_link_is_refused(tmp_path, folder):
    target = written_folder(tmp_path / "filled") if folder else tmp_path / "filled.png"
    if not folder:
        _grey16(target)
    link = tmp_path / ("link" if folder else "link.png")
    link.symlink_to(target)
    with pytest.raises(DepthloopError, match=f"{link}: is a symbolic link to {target}"):
        check_output(link, [], overwrite=True, folder=folder)
    assert link.is_symlink()


def test_a_file_output_must_end_in_its_suffix(tmp_path):
    with pytest.raises(DepthloopError, match="out.pfm: output of one frame .* must be a .png"):
        check_output(tmp_path / "out.pfm", [], overwrite=False, folder=False, suffix=".png")
    check_output(tmp_path / "OUT.PNG", [], overwrite=False, folder=False, suffix=".png")
    check_output(tmp_path / "out.png", [], overwrite=False, folder=True, suffix=".png")  # a folder


@pytest.mark.parametrize("folder", [True, False])
def test_an_existing_output_of_the_other_kind_is_refused(tmp_path, folder):
    out = tmp_path / "out"
    if folder:
        out.write_text("a file")
    else:
        written_folder(out)
    found, expected = ("a file", "a folder") if folder else ("a folder", "a file")
    with pytest.raises(DepthloopError, match=f"is {found}, but this command writes {expected}"):
        check_output(out, [], overwrite=True, folder=folder)


# --------------------------------------------------------------------------- stage outputs


def test_stage_outputs_that_overlap_are_refused(tmp_path):
    prepared, inside = tmp_path / "prepared", tmp_path / "prepared" / "gen_0"
    with pytest.raises(DepthloopError, match=f"{prepared}: is, holds or lies inside the output"):
        check_stage_outputs([], folders=[(prepared, ("*",)), (inside, ("*",))])
    metrics = tmp_path / "m.json"
    with pytest.raises(DepthloopError, match="lies inside the output .*m.json; give each its own"):
        check_stage_outputs([], files=[(metrics, ".json"), (metrics, ".json")])
    with pytest.raises(DepthloopError, match=INPUT):
        check_stage_outputs([tmp_path / "in"], folders=[(tmp_path / "in" / "out", ("*",))])
    assert listing(tmp_path) == []


def test_a_stage_folder_holding_an_entry_it_does_not_write_is_refused(tmp_path):
    out = tmp_path / "gen_1"
    out.mkdir()
    for name in ("disparity", "index.json", "notes.txt", "a", "b", "c"):
        (out / name).write_text("x")
    entries = ("disparity", "*.json")
    with pytest.raises(DepthloopError, match="holds a, b, c, ..., which this stage does not"):
        check_stage_outputs([], folders=[(out, entries)])
    for name in ("a", "b", "c"):
        (out / name).unlink()
    with pytest.raises(DepthloopError, match="holds notes.txt, which this stage does not write"):
        check_stage_outputs([], folders=[(out, entries)])
    (out / "notes.txt").unlink()
    check_stage_outputs([], folders=[(out, entries), (tmp_path / "missing", entries)])
    assert sorted(p.name for p in out.iterdir()) == ["disparity", "index.json"]


def test_a_stage_folder_that_is_a_file_or_a_link_is_refused(tmp_path):
    out = tmp_path / "gen_1"
    out.write_text("x")
    with pytest.raises(DepthloopError, match="is a file, but this stage writes a folder"):
        check_stage_outputs([], folders=[(out, ("*",))])
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(DepthloopError, match=f"{link}: is a symbolic link to"):
        check_stage_outputs([], folders=[(link, ("*",))])


def test_a_stage_file_needs_its_suffix_and_is_not_a_folder(tmp_path):
    with pytest.raises(DepthloopError, match="notes.txt: this output is a .json file; give a"):
        check_stage_outputs([], files=[(tmp_path / "notes.txt", ".json")])
    (tmp_path / "m.json").mkdir()
    with pytest.raises(DepthloopError, match="m.json: is a folder; give the path of the .json"):
        check_stage_outputs([], files=[(tmp_path / "m.json", ".json")])
    check_stage_outputs([], files=[(tmp_path / "M.JSON", ".json")])


# ------------------------------------------------------------------------------ normalised


def test_normalised_resolves_the_folders_but_not_a_last_name_link(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "real").mkdir()
    (tmp_path / "linked").symlink_to(tmp_path / "real")
    (tmp_path / "last").symlink_to(tmp_path / "real")
    assert normalised("typo/../out") == tmp_path / "out"
    assert not (tmp_path / "typo").exists()
    assert normalised("..") == tmp_path.parent
    assert normalised(".") == tmp_path
    assert normalised("linked/out.png") == tmp_path / "real" / "out.png"
    assert normalised("last") == tmp_path / "last"  # the link itself, not its target
