"""What the DVC stages refuse to read: a truncated, non-PNG, 8-bit, wrongly sized or missing file
of the source tree, an empty split, a root that is not Cityscapes, a name that is not UTF-8, a
camera whose values are not positive numbers (or a folder), a split listed twice and invalid
params.yaml values (a diverging learning rate among them). The unit tables for the same errors
live in tests/unit/io/test_cityscapes.py and tests/unit/test_params.py; here each case runs a
real stage in a forked process and checks what a user sees: exit code 2, one line
``<stage>: error: <file>: ...``, no traceback and nothing written.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from depthloop.io.cityscapes import Frame, frame_path, write_png
from tests.helpers import (
    BAD_TREE_COUNTS,
    CASE_TIMEOUT_S,
    TINY_CAMERA,
    ForkedRun,
    assert_refused,
    base_params,
    forkserver,
    non_utf8_city,
    prepare_args,
    prepare_options,
    run_stage_forked,
    snapshot,
    stage_case,
    tree,
    write_tiny_tree,
)

# each stage case runs in a process forked from a forkserver that imported the stages once
FORKSERVER = forkserver(["depthloop.cli", "stages.prepare", "stages.train", "tests.helpers"])
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


# ---------------------------------------------------------------------------------- harness


def run_stage(stage: str, args: list[str], cwd: Path, params: dict):
    """``python -m stages.<stage> ARGS`` in ``cwd`` with ``params``, in a forked process."""
    return run_stage_forked(FORKSERVER, stage, args, cwd, params)


LAST_FRAME = Frame("test", "city2", 0, 0)  # read last: earlier frames are half-written by then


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


# --------------------------------------------------------- damaged files of the source tree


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


# ------------------------------------------------------------------------- cameras that lie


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


# ----------------------------------------------------------------------------------- params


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


def test_prepare_refuses_a_split_listed_twice(work, tmp_path):
    options = prepare_options(work)
    result = stage_case(
        work, tmp_path, "prepare", options, "params.yaml", "lists val twice", ("val", "val")
    )
    assert "list each split once" in result.last_line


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
