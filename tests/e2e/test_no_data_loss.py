"""No data loss: what a hostile but realistic user does to ``depthloop`` and the stages.

Every case runs the command in its own process and checks what the user sees: the exit code, one
line naming the file, nothing written and every input byte-identical (a snapshot of the whole
work folder before and after). The processes are forked from a ``multiprocessing`` forkserver
that imported depthloop once: a real exit status, real signals, and a crash that cannot take
pytest down, without two seconds of imports per case.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import cast

import numpy as np
import pytest
import torch
import yaml

from depthloop.cli import main as cli_main
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import Frame, frame_path, read_disparity, write_png
from depthloop.io.guards import MARKER
from depthloop.io.temporaries import TMP_MARKER, TMP_PREFIX, temporary_proof
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND
from depthloop.network.unet import UNet
from tests.helpers import (
    ROOT,
    SUBPROCESS_TIMEOUT_S,
    TINY_CAMERA,
    ForkedRun,
    base_params,
    forkserver,
    output_bias,
    prepare_args,
    save_tiny_checkpoint,
    shown,
    snapshot,
    tiny_frame_arrays,
    write_tiny_tree,
)

MODEL_SIZE = (32, 16)
MODEL_ARGS = {"in_channels": 2, "out_channels": 1, "base_width": 4, "depth": 2, "separable": False}
CASE_TIMEOUT_S = 60
FORKSERVER = forkserver(
    [
        "depthloop.cli",
        "depthloop.network.export",
        "stages.prepare",
        "tests.helpers",
        "test_no_data_loss",
    ]
)


# ------------------------------------------------------------------------------------ harness


Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


@pytest.fixture
def work(tmp_path) -> Path:
    """The user's folder: a tree, checkpoints, notes; every case snapshots it."""
    root = tmp_path / "work"
    write_tiny_tree(root / "cityscapes", {"val": 2, "test": 2}, with_right=False)
    models = root / "models"
    save(models / "completion.pt", COMPLETION_KIND, MODEL_ARGS)
    save(models / "completion_rgb.pt", COMPLETION_KIND, MODEL_ARGS | {"in_channels": 5})
    save(models / "unet.pt", LOOP_KIND, MODEL_ARGS | {"in_channels": 3})
    (root / "notes.txt").write_text("a user's own notes\n")
    return root


def save(path: Path, kind: str, args: dict) -> Path:
    torch.manual_seed(0)
    model = UNet(**args).eval()
    with torch.no_grad():
        output_bias(model).fill_(0.2)  # about 6 px: holes get a positive value
    save_tiny_checkpoint(path, model, kind, args, MODEL_SIZE, 32.0)
    if args["in_channels"] == 5:  # completion with RGB: what the stage stores for use_rgb
        raw = torch.load(path, weights_only=True)
        raw["extra"]["use_rgb"] = True
        torch.save(raw, path)
    return path


def tree(work: Path) -> Path:
    return work / "cityscapes"


def model(work: Path, name: str = "completion") -> Path:
    return work / "models" / f"{name}.pt"


def one_disparity(work: Path) -> Path:
    return frame_path(tree(work), "disparity", Frame("test", "city1", 0, 0))


def assert_refused(
    result: ForkedRun, code: int, path, problem: str, prog: str = "depthloop"
) -> None:
    assert result.wait() == code, result.output
    assert "Traceback" not in result.output, result.output
    assert result.last_line.startswith(f"{prog}: error: {shown(path)}: "), result.last_line
    assert problem in result.last_line, result.last_line


def refuse_case(work, tmp_path, argv, path, problem, cwd=None, code=2):
    """Run ``depthloop ARGV``: it must fail cleanly and leave ``work`` exactly as it was."""
    before = snapshot(work)
    result = Run(argv, cwd or work, tmp_path / "logs")
    assert_refused(result, code, path, problem)
    assert snapshot(work) == before
    return result


# ---------------------------------------------------- 1. OUTPUT is the working folder or above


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


# ------------------------------------------------- 2. --overwrite replaces only its own output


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


# --------------------------------------------------- 3. a split is a name, never a path


@pytest.mark.parametrize("command", ["fill", "predict"])
@pytest.mark.parametrize("split", ["ABSOLUTE", "../cityscapes/leftImg8bit/test", "test/city1"])
def test_split_that_is_a_path_is_refused(work, tmp_path, command, split):
    if split == "ABSOLUTE":
        split = str(tree(work) / "leftImg8bit" / "test")  # fill once wrote into the source tree
    flag = ["--model", model(work)] if command == "fill" else ["--loop-model", model(work, "unet")]
    argv = [command, tree(work), work / "out", *flag, "--splits", split]
    refuse_case(work, tmp_path, argv, tree(work) / "leftImg8bit", f"split {split!r} is not a")


# ----------------------------------------------------- 4. two runs on one OUTPUT at once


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


# ------------------------------------------------------------ 5. file names that are not UTF-8

BAD_NAME = os.fsdecode(b"bad\xffname")


def test_single_file_with_a_non_utf8_name_is_filled(work, tmp_path):
    source = work / f"{BAD_NAME}.png"
    source.write_bytes(one_disparity(work).read_bytes())
    out = work / f"{BAD_NAME}_filled.png"
    result = Run(["fill", source, out, "--model", model(work)], work, tmp_path)
    assert result.wait() == 0, result.output
    measured, filled = read_disparity(source), read_disparity(out)
    np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
    assert f"into {shown(out)}" in result.last_line
    assert [p for p in work.iterdir() if p.name.startswith(TMP_PREFIX)] == []


def non_utf8_city(root: Path) -> Path:
    """Rename the test split's city folder to a name that is not UTF-8; return one image."""
    for kind in ("leftImg8bit", "disparity", "camera", "disparity_gt"):
        folder = root / kind / "test" / "city1"
        if folder.exists():
            for path in folder.iterdir():
                path.rename(path.with_name(path.name.replace("city1", BAD_NAME)))
            folder.rename(folder.with_name(BAD_NAME))
    return sorted((root / "leftImg8bit" / "test" / BAD_NAME).iterdir())[0]


def test_tree_with_a_non_utf8_name_is_refused(work, tmp_path):
    bad = non_utf8_city(tree(work))
    argv = ["fill", tree(work), work / "out", "--model", model(work)]
    refuse_case(work, tmp_path, argv, bad, "name is not valid UTF-8; rename it")


def run_prepare(work: Path, tmp_path: Path) -> tuple[ForkedRun, dict]:
    """Start the prepare stage on the work tree; return it and the tree's snapshot before."""
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(tree(work)), "splits": ["val", "test"]}
    params["prepare"] |= {"width": 32, "height": 16, "panels": 1}
    project = work / "project"
    project.mkdir()
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    before = snapshot(tree(work))
    return Run(prepare_args(project / "out"), project, tmp_path / "logs", "prepare"), before


def test_prepare_refuses_a_non_utf8_name(work, tmp_path):
    bad = non_utf8_city(tree(work))
    result, before = run_prepare(work, tmp_path)
    assert_refused(result, 2, bad, "name is not valid UTF-8", prog="prepare")
    assert sorted(p.name for p in (work / "project").iterdir()) == ["params.yaml"]
    assert snapshot(tree(work)) == before


# ------------------------------------------------------- 6. tracebacks that became messages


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


def test_png_header_claiming_a_huge_image_is_refused(work, tmp_path):
    source = work / "huge.png"
    data = bytearray(one_disparity(work).read_bytes())
    data[16:24] = (40000).to_bytes(4, "big") * 2  # IHDR width and height
    source.write_bytes(bytes(data))
    argv = ["fill", source, work / "out.png", "--model", model(work)]
    refuse_case(work, tmp_path, argv, source, "PNG header claims 40000x40000 pixels")


@pytest.mark.parametrize("onto", ["folder", "checkpoint"])
def test_export_onnx_onto_a_folder_or_a_checkpoint_is_refused(work, tmp_path, onto):
    output = {"folder": work / "models", "checkpoint": model(work, "unet")}[onto]
    problem = {"folder": "is a folder", "checkpoint": "must be a .onnx file"}[onto]
    argv = ["export-onnx", model(work), output, "--overwrite"]
    refuse_case(work, tmp_path, argv, output, problem)


def crafted(work: Path, **changes) -> Path:
    """A copy of the completion checkpoint with stored values replaced."""
    raw = torch.load(model(work), weights_only=True)
    for key, value in changes.items():
        if key == "nan_weights":
            raw["state_dict"] = {
                name: t.fill_(float("nan")) if t.is_floating_point() else t
                for name, t in raw["state_dict"].items()
            }
        elif key in MODEL_ARGS:
            raw["model_args"] = raw["model_args"] | {key: value}
        else:
            raw[key] = value
    path = work / "crafted.pt"
    torch.save(raw, path)
    return path


CRAFTED = {
    "input_size_zero": ({"input_size": (0, 0)}, "input_size is (0, 0), expected"),
    "input_size_text": ({"input_size": ("a", "b")}, "input_size is ('a', 'b'), expected"),
    "depth_40": ({"depth": 40}, "model_args.depth is 40, expected an int in 1..8"),
    "huge_width": ({"base_width": 256, "depth": 8}, "channels at the deepest level"),
    "nan_weights": ({"nan_weights": True}, "hold NaN or inf: training diverged"),
    "target_scale_zero": ({"target_scale": 0.0}, "target_scale is 0.0, expected a finite"),
    "target_scale_inf": ({"target_scale": float("inf")}, "target_scale is inf, expected"),
}


@pytest.mark.parametrize("case", CRAFTED)
def test_crafted_checkpoint_is_refused_before_building(work, tmp_path, case):
    changes, problem = CRAFTED[case]
    path = crafted(work, **changes)
    argv = ["fill", tree(work), work / "out", "--model", path]
    refuse_case(work, tmp_path, argv, path, problem)


def test_checkpoint_error_says_the_file_is_not_to_be_trusted(work, tmp_path):
    path = work / "pickled.pt"
    torch.save({"kind": COMPLETION_KIND, "params": Path("x")}, path)  # not weights-only
    argv = ["fill", tree(work), work / "out", "--model", path]
    result = refuse_case(work, tmp_path, argv, path, "not a depthloop checkpoint")
    assert "must not be trusted" in result.last_line
    assert "weights_only=False" not in result.output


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


# ---------------------------------------------------------------- 7. training that diverges


def test_infinite_learning_rate_stops_training_with_no_checkpoint(work, tmp_path, prepared_tree):
    prepared, gen0, _ = prepared_tree
    params = base_params()
    params["train"] |= {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2}
    params["train"] |= {"num_workers": 0, "nproc": 1, "device": "cpu", "lr": float("inf")}
    project = work / "project"
    project.mkdir()
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = project / "out"
    argv = ["--k", "1", "--prepared", prepared, "--target", gen0, "--model", out / "unet_1.pt"]
    argv += ["--log", out / "iter_1.tsv", "--resume", out / "resume_1.pt"]
    before = snapshot(prepared) | snapshot(gen0)
    result = Run(argv, project, tmp_path / "logs", stage="train")
    # params.yaml's typed check refuses it before training starts (train_model checks it too,
    # for callers of the library: tests/unit/training/test_training.py)
    assert_refused(
        result, 2, "params.yaml", "train.lr must be a positive number, found inf", "train"
    )
    assert not out.exists()
    assert snapshot(prepared) | snapshot(gen0) == before


# ---------------------------------------------------------------- 8. cameras that lie


@pytest.mark.parametrize(
    ("key", "value"),
    [("baseline", 0.0), ("baseline", -0.2), ("baseline", float("nan")), ("fx", 0.0)],
)
def test_prepare_refuses_a_camera_without_a_positive_baseline_or_focal(work, tmp_path, key, value):
    camera = frame_path(tree(work), "camera", Frame("test", "city1", 0, 1))
    data = TINY_CAMERA.to_dict()
    data["extrinsic" if key == "baseline" else "intrinsic"][key] = value
    camera.write_text(json.dumps(data))
    result, before = run_prepare(work, tmp_path)
    section = "extrinsic" if key == "baseline" else "intrinsic"
    problem = f"{section}.{key} must be a finite number > 0, found {value!r}; fix the file"
    assert_refused(result, 2, camera, problem, prog="prepare")
    assert sorted(p.name for p in (work / "project").iterdir()) == ["params.yaml"]
    assert snapshot(tree(work)) == before


# ------------------------------------------------------------------------------- smaller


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


def test_rgb_for_a_model_that_does_not_read_it_is_refused(work, tmp_path):
    rgb = frame_path(tree(work), "leftImg8bit", Frame("test", "city1", 0, 0))
    argv = ["fill", one_disparity(work), work / "out.png", "--model", model(work), "--rgb", rgb]
    refuse_case(work, tmp_path, argv, rgb, "does not read RGB; drop --rgb")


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


# ================================================ second round: stages, links, the commit

# ----------------------------------------------- 9. a stage's outputs against its own inputs


def stage_project(work: Path, tmp_path: Path, splits=("val", "test")) -> Path:
    """A project folder beside ``work`` (not above it) whose params read the work tree."""
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(tree(work)), "splits": list(splits)}
    params["prepare"] |= {"width": 32, "height": 16, "panels": 1}
    project = tmp_path / "project"
    project.mkdir(exist_ok=True)
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return project


def flags(options: dict) -> list:
    return [item for key, value in options.items() for item in (f"--{key}", value)]


def prepare_options(work: Path, **changes) -> dict:
    out = work / "out"
    return {
        "synthetic": out / "unused",
        "prepared": out / "prepared",
        "gen0": out / "gen_0",
        "panels": out / "panels",
        "metrics": out / "prepare.json",
    } | changes


def stage_case(work, tmp_path, stage, options, path, problem, splits=("val", "test")):
    """Run ``python -m stages.STAGE``: it must refuse ``path`` and leave ``work`` as it was."""
    project = stage_project(work, tmp_path, splits)
    (work / "results").mkdir(exist_ok=True)
    (work / "results" / "mine.txt").write_text("keep me\n")
    before = snapshot(work)
    result = Run(flags(options), project, tmp_path / "logs", stage=stage)
    assert_refused(result, 2, path, problem, prog=stage)
    assert snapshot(work) == before
    return result


INPUT = "is, holds or lies inside the input"
PREPARE_CASES = {
    # its own input: exit 0 with the input gone, before
    "prepared is the input": ("prepared", lambda w: tree(w), INPUT),
    # the input's parent: exit 2 'nothing was written' with the input and notes deleted, before
    "gen0 holds the input": ("gen0", lambda w: w, INPUT),
    "panels is a user's folder": ("panels", lambda w: w / "results", "which this stage does not"),
    "gen0 is the prepared output": ("gen0", lambda w: w / "out" / "prepared", "inside the output"),
    "metrics is a text file": ("metrics", lambda w: w / "notes.txt", "give a path ending .json"),
}


@pytest.mark.parametrize("case", PREPARE_CASES)
def test_prepare_refuses_outputs_over_its_inputs_and_foreign_folders(work, tmp_path, case):
    option, where, problem = PREPARE_CASES[case]
    path = where(work)
    options = prepare_options(work, **{option: path})
    stage_case(work, tmp_path, "prepare", options, path, problem)
    assert not (work / "out").exists()  # no output of the others was left behind


def test_prepare_refuses_the_working_folder_as_an_output(work, tmp_path):
    options = prepare_options(work, panels=Path("."))
    stage_case(work, tmp_path, "prepare", options, Path("."), "the working folder")


def test_prepare_replaces_its_own_outputs(work, tmp_path):
    """The guard recognises a stage's own earlier output without a marker in it (its DVC hash
    stays that of its data): a second run replaces it."""
    project = stage_project(work, tmp_path)
    options = prepare_options(work)
    first = Run(flags(options), project, tmp_path / "logs", stage="prepare")
    assert first.wait() == 0, first.output
    written = snapshot(work / "out")
    assert not any(MARKER in name for name in written)
    again = Run(flags(options), project, tmp_path / "logs", stage="prepare")
    assert again.wait() == 0, again.output
    assert snapshot(work / "out") == written


def other_stage_options(work: Path) -> dict:
    """Every other stage with one output on one of its inputs (or on a user's folder)."""
    cs, models = tree(work), work / "models"
    new = work / "new"
    return {
        "predict": (
            {"k": 1, "model": models / "unet.pt", "prepared": cs, "out": cs / "disparity"},
            "out",
            INPUT,
        ),
        "fill": (
            {
                "k": 1,
                "gen0": cs,
                "prediction": new / "pred",
                "target": new / "gen",
                "prepared": new / "prepared",
                "out": new / "out",
                "metrics": new / "m.json",
                "scores": new / "s.json",
                "panels": cs / "leftImg8bit",
            },
            "panels",
            INPUT,
        ),
        "train": (
            {
                "k": 1,
                "prepared": cs,
                "target": new / "gen0",
                "model": cs / "unet_1.pt",
                "log": new / "log.tsv",
            },
            "model",
            INPUT,
        ),
        "train_completion": (
            {
                "prepared": new / "prepared",
                "gen0": new / "gen0",
                "target": new / "gen",
                "loop-model": models / "unet.pt",
                "model": models / "unet.pt",
                "log": new / "log.tsv",
                "metrics": new / "m.json",
                "scores": new / "s.json",
            },
            "model",
            INPUT,
        ),
        "train_guided": (
            {
                "name": "gt",
                "prepared": new / "prepared",
                "gen0": new / "gen0",
                "model": new / "m.pt",
                "log": new / "m.pt",
            },
            "model",
            "inside the output",
        ),
        "evaluate": (
            {
                "prepared": new / "prepared",
                "gen0": cs,
                "loop-model": models / "unet.pt",
                "completion-model": models / "completion.pt",
                "metrics": new / "m.json",
                "plot": new / "m.csv",
                "panels": work / "results",
            },
            "panels",
            "which this stage does not write",
        ),
        "synthesize": ({"out": work}, "out", "which this stage does not write"),
        "figures": (
            {"logs": str(work / "log_{k}.png"), "out": work / "log_1.png"},
            "out",
            INPUT,
        ),
    }


@pytest.mark.parametrize(
    "stage",
    [
        "predict",
        "fill",
        "train",
        "train_completion",
        "train_guided",
        "evaluate",
        "synthesize",
        "figures",
    ],
)
def test_every_stage_refuses_outputs_over_inputs_before_any_work(work, tmp_path, stage):
    options, refused, problem = other_stage_options(work)[stage]
    path = options[refused]
    stage_case(work, tmp_path, stage, options, path, problem)
    assert not (work / "new").exists()


# ----------------------------------------------------- 10. inputs reached through a link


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


# --------------------------------------- 11. an interrupt in the middle of an overwrite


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


# ------------------------------------------------------------- 12. a split listed twice


def test_prepare_refuses_a_split_listed_twice(work, tmp_path):
    options = prepare_options(work)
    result = stage_case(
        work, tmp_path, "prepare", options, "params.yaml", "lists val twice", ("val", "val")
    )
    assert "list each split once" in result.last_line


def test_fill_refuses_a_split_listed_twice(work, tmp_path):
    argv = ["fill", tree(work), work / "out", "--method", "nearest", "--splits", "test", "test"]
    refuse_case(work, tmp_path, argv, tree(work) / "leftImg8bit", "--splits lists test twice")


# ---------------------------------------------------------- 13. camera values that are text


@pytest.mark.parametrize("value", [True, "0.2"])
def test_prepare_refuses_a_camera_value_that_is_not_a_number(work, tmp_path, value):
    camera = frame_path(tree(work), "camera", Frame("test", "city1", 0, 1))
    data = TINY_CAMERA.to_dict()
    data["extrinsic"]["baseline"] = value
    camera.write_text(json.dumps(data))
    problem = f"extrinsic.baseline must be a JSON number, found {value!r}; write it as a number"
    stage_case(work, tmp_path, "prepare", prepare_options(work), camera, problem)


def test_prepare_refuses_a_camera_path_that_is_a_folder(work, tmp_path):
    camera = frame_path(tree(work), "camera", Frame("test", "city1", 0, 1))
    camera.unlink()
    camera.mkdir()
    stage_case(work, tmp_path, "prepare", prepare_options(work), camera, "is a folder")


# -------------------------------------------------------- 14. OUTPUT given as .. or typo/..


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


# ------------------------------------------------------- 15. a map with no measured pixel


def test_single_map_with_no_measured_pixel_names_the_file(work, tmp_path):
    empty = work / "empty.png"
    write_png(empty, np.zeros((16, 32), np.uint16))
    argv = ["fill", empty, work / "out.png", "--method", "nearest"]
    refuse_case(work, tmp_path, argv, empty, "has no measured pixel")


def test_tree_fills_every_other_frame_and_names_one_with_no_measured_pixel(work, tmp_path):
    empty = one_disparity(work)
    write_png(empty, np.zeros_like(read_disparity(empty)))
    out = work / "out"
    result = Run(["fill", tree(work), out, "--method", "nearest"], work, tmp_path)
    assert result.wait() == 1, result.output
    line = result.last_line
    assert line.startswith(f"depthloop: error: {empty}: has no measured pixel"), line
    assert f"the other 3 frame(s) were written to {out}" in line
    written = sorted(p.name for p in out.rglob("*_disparity.png"))
    assert len(written) == 3 and empty.name not in written


# ------------------------------------------------------------- 16. smaller messages


def test_png_with_bytes_after_iend_is_read(work, tmp_path):
    source = work / "trailing.png"
    source.write_bytes(one_disparity(work).read_bytes() + b"\0" * 100)
    result = Run(["fill", source, work / "out.png", "--method", "nearest"], work, tmp_path)
    assert result.wait() == 0, result.output


def test_undecodable_png_prints_no_libpng_line(work, tmp_path):
    """A PNG whose chunks pass their CRC but whose image data is garbage: libpng's own
    'libpng error' line stayed on stderr above ours."""
    import struct
    import zlib

    source = work / "garbage.png"
    data = bytearray(one_disparity(work).read_bytes())
    start = data.index(b"IDAT")
    (length,) = struct.unpack(">I", data[start - 4 : start])
    data[start + 6 : start + 4 + length] = b"\xab" * (length - 2)  # zlib header kept
    crc = zlib.crc32(bytes(data[start : start + 4 + length]))
    data[start + 4 + length : start + 8 + length] = crc.to_bytes(4, "big")
    source.write_bytes(bytes(data))
    argv = ["fill", source, work / "out.png", "--method", "nearest"]
    result = refuse_case(work, tmp_path, argv, source, "could not be decoded")
    assert "libpng" not in result.output


@pytest.mark.parametrize("hidden", ["leftImg8bit/.ipynb_checkpoints", "leftImg8bit/test/.ipynb"])
def test_hidden_folders_in_a_tree_are_skipped(work, tmp_path, hidden):
    folder = tree(work) / hidden
    folder.mkdir()
    (folder / "city1_000000_000000-checkpoint_leftImg8bit.png").write_bytes(b"not an image")
    result = Run(["fill", tree(work), work / "out", "--method", "nearest"], work, tmp_path)
    assert result.wait() == 0, result.output
    assert len(list((work / "out").rglob("*_disparity.png"))) == 4


def test_frame_name_that_is_not_cityscapes_names_the_file_and_the_fix(work, tmp_path):
    left = frame_path(tree(work), "leftImg8bit", Frame("test", "city1", 0, 0))
    bad = left.with_name("city1_0_0_leftImg8bit.png")
    left.rename(bad)
    argv = ["fill", tree(work), work / "out", "--method", "nearest"]
    result = refuse_case(work, tmp_path, argv, bad, "not a Cityscapes frame name")
    assert "rename the file or move it out of the tree" in result.last_line


def _missing(path: Path) -> None:
    path.unlink()


def _not_png(path: Path) -> None:
    path.write_bytes(b"GIF89a")


def _eight_bit(path: Path) -> None:
    write_png(path, np.zeros((16, 32, 3), np.uint8))


@pytest.mark.parametrize(
    ("damage", "fix"),
    [
        (_missing, "missing; check the path"),
        (_not_png, "wrong signature); convert it to PNG"),
        (_eight_bit, "save the map as uint16 codes"),
    ],
)
def test_unreadable_input_messages_say_the_fix(work, tmp_path, damage, fix):
    source = work / "input.png"
    source.write_bytes(one_disparity(work).read_bytes())
    damage(source)
    argv = ["fill", source, work / "out.png", "--method", "nearest"]
    refuse_case(work, tmp_path, argv, source, fix)


def test_sighup_removes_temporaries_like_sigterm(work, tmp_path):
    source = many_frames(work, 60)
    before = snapshot(work)
    result = Run(["fill", source, work / "filled", "--model", model(work)], work, tmp_path)
    wait_for_temporary(work, "filled", result, files=True)
    os.kill(result.process.pid, signal.SIGHUP)
    assert result.wait() == 129, result.output
    assert result.last_line.endswith("interrupted by SIGHUP; unfinished outputs were removed")
    assert snapshot(work) == before


# ------------------------------------------ 17. --overwrite of a single file it did not write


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


def test_export_onnx_overwrite_refuses_a_file_that_is_not_onnx(work, tmp_path):
    out = work / "model.onnx"
    out.write_text("not a model\n")
    argv = ["export-onnx", model(work), out, "--overwrite"]
    refuse_case(work, tmp_path, argv, out, "is not an ONNX model")


# -------------------------------------- 18. the entry points the issue did not name, probed


def test_predict_refuses_an_output_its_input_tree_links_into(work, tmp_path):
    out = work / "predicted"
    argv = ["predict", tree(work), out, "--loop-model", model(work, "unet")]
    assert Run(argv, work, tmp_path).wait() == 0
    (tree(work) / "leftImg8bit" / "extra").symlink_to(out)
    refuse_case(work, tmp_path, [*argv, "--overwrite"], out, f"{INPUT} {tree(work)} (reached as")


def test_export_onnx_overwrite_replaces_its_own_model(work, tmp_path):
    out = work / "model.onnx"
    argv = ["export-onnx", model(work), out]
    assert Run(argv, work, tmp_path).wait() == 0
    again = Run([*argv, "--overwrite"], work, tmp_path)
    assert again.wait() == 0, again.output


def run_module(module: str, args: list, cwd: Path):
    import subprocess

    root = ROOT
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", module, *map(str, args)]
    return subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S
    )


@pytest.mark.parametrize(
    ("option", "name", "problem"),
    [
        ("--markdown", "notes.md", "so seeds did not write it"),
        ("--out", "notes.txt", "give a path ending .json"),
    ],
)
def test_seeds_refuses_a_file_it_did_not_write_before_reading_experiments(
    work, tmp_path, option, name, problem
):
    path = work / name
    path.write_text("# my own notes\n")
    before = snapshot(work)
    result = run_module("depthloop.evaluation.seeds", [option, path], work)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"seeds: error: {path}: ")
    assert problem in result.stderr
    assert snapshot(work) == before


def test_speed_bench_refuses_an_output_inside_its_input_before_timing(work, tmp_path):
    out = tree(work) / "bench.json"
    before = snapshot(work)
    result = run_module("tools.speed", ["--prepared", tree(work), "--out", out], work)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"bench: error: {out}: ")
    assert INPUT in result.stderr
    assert snapshot(work) == before
