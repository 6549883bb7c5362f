"""No data loss, third round: the confidence output, the temporary sweep, the cluster, tiny frames.

As in ``test_no_data_loss.py``: every case runs ``depthloop`` in its own process (forked from a
forkserver that imported depthloop once), checks the exit code and the last line, and hashes
the user's folder before and after. The cluster cases use local Dask clusters started here.
"""

from __future__ import annotations

import errno
import functools
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from depthloop.command.frame_jobs import Job
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import Frame, frame_path, read_disparity, write_png
from depthloop.io.temporaries import LOCK_SUFFIX, TMP_MARKER, TMP_PREFIX, temporary_proof
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND
from depthloop.network.unet import UNet
from tests.helpers import (
    ForkedRun,
    forkserver,
    output_bias,
    save_tiny_checkpoint,
    snapshot,
    tiny_confidence_table,
    tiny_frame_arrays,
    tiny_guided_checkpoint,
    write_tiny_tree,
)

MODEL_SIZE = (32, 16)
MODEL_ARGS = {"in_channels": 2, "out_channels": 1, "base_width": 4, "depth": 2, "separable": False}
CASE_TIMEOUT_S = 90
DRIVER_THREADS = 3  # torch threads of a run: neither a Dask worker's 1 nor this machine's default
FORKSERVER = forkserver(["depthloop.cli", "tests.helpers", "test_no_data_loss_round3"])


# ------------------------------------------------------------------------------------ harness


Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


def without(entries: dict[str, str], top: str) -> dict[str, str]:
    """``entries`` less ``top`` and everything under it."""
    return {k: v for k, v in entries.items() if k != top and not k.startswith(top + os.sep)}


def refused(result: ForkedRun, code: int, path, problem: str) -> None:
    assert result.wait() == code, result.output
    assert "Traceback" not in result.output, result.output
    assert result.last_line.startswith(f"depthloop: error: {path}: "), result.last_line
    assert problem in result.last_line, result.last_line


def save(path: Path, kind: str, args: dict) -> Path:
    torch.manual_seed(0)
    model = UNet(**args).eval()
    with torch.no_grad():
        output_bias(model).fill_(0.2)  # about 6 px: holes get a positive value
    return save_tiny_checkpoint(path, model, kind, args, MODEL_SIZE, 32.0)


@pytest.fixture
def work(tmp_path) -> Path:
    """The user's folder: a tree, checkpoints, notes; every case snapshots it."""
    root = tmp_path / "work"
    write_tiny_tree(root / "cityscapes", {"val": 2, "test": 2}, with_right=False)
    save(root / "models" / "completion.pt", COMPLETION_KIND, MODEL_ARGS)
    save(root / "models" / "unet.pt", LOOP_KIND, MODEL_ARGS | {"in_channels": 3})
    tiny_guided_checkpoint(root / "models" / "guided.pt")
    tiny_confidence_table(root / "models" / "confidence.json")  # calibrates its confidence
    (root / "notes.txt").write_text("a user's own notes\n")
    return root


def tree(work: Path) -> Path:
    return work / "cityscapes"


def guided(work: Path) -> list:
    return ["--model", work / "models" / "guided.pt"]


FIRST = Frame("test", "city1", 0, 0)


def one_frame(work: Path) -> list:
    """A single disparity map and its RGB image (the guided filler reads both)."""
    disparity = frame_path(tree(work), "disparity", FIRST)
    return [disparity, "--rgb", frame_path(tree(work), "leftImg8bit", FIRST)]


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(TMP_PREFIX))


# ------------------------------------------------ 1. OUTPUT and --confidence: both or neither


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
    refused(result, 2, failed, problem)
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
    refused(result, 2, failed, "permission denied; nothing was written")
    assert snapshot(work) == before
    assert temporaries(work) == []


# ------------------------------------------------- 2. the sweep removes only its own temporaries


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


# ----------------------------------------------------------------- 3. export-onnx --overwrite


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
    refused(Run(argv, work, tmp_path), 2, out, "is not an ONNX model depthloop exported")
    assert snapshot(work) == before


# -------------------------------------------------------- 7, 8. the band; maps too small to match


def twenty_px_pair(work: Path) -> tuple[Path, Path, Path]:
    """A 20 px wide map whose every measurement is 60 px, with a 12 px band, and a pair whose
    texture matches at 7 px there: SGBM's band match contradicts every measurement."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (24, 27, 3), dtype=np.uint8)
    codes = np.zeros((24, 20), np.uint16)
    codes[:, 12:] = 60 * 256 + 1  # Cityscapes: d = (p - 1) / 256
    paths = work / "narrow.png", work / "narrow_left.png", work / "narrow_right.png"
    for path, image in zip(paths, (codes, texture[:, :20], texture[:, 7:]), strict=True):
        write_png(path, np.ascontiguousarray(image))
    return paths


def test_band_matches_that_contradict_the_map_fall_back_to_the_background_fill(work, tmp_path):
    disparity, left, right = twenty_px_pair(work)
    out = work / "filled.png"
    before = snapshot(work)
    argv = ["fill", disparity, out, "--rgb", left, "--right", right]
    result = Run(argv, work, tmp_path)
    assert result.wait() == 0, result.output
    assert "stereo_background" in result.last_line
    filled = (read_disparity(out).astype(np.float32) - 1) / 256
    np.testing.assert_array_equal(filled, 60.0)  # the band too: the map's own 60 px
    assert without(snapshot(work), "filled.png") == before


def tiny_map(work: Path, height: int, width: int) -> list:
    """A map ``height`` x ``width`` with measurements on every other row, and its views."""
    rng = np.random.default_rng(1)
    codes = np.zeros((height, width), np.uint16)
    codes[::2, -1] = 3 * 256 + 1
    view = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    paths = [work / f"tiny_{name}.png" for name in ("map", "left", "right")]
    images: list[np.ndarray] = [codes, view, view]
    for path, image in zip(paths, images, strict=True):
        write_png(path, image)
    return [paths[0], "--rgb", paths[1], "--right", paths[2]]


@pytest.mark.parametrize("size", [(200, 1), (200, 2), (1, 200), (4, 40)])
@pytest.mark.parametrize("method", ["default", "guided"])
def test_maps_too_small_for_the_matcher_are_filled(work, tmp_path, size, method):
    source = tiny_map(work, *size)
    out = work / "filled.png"
    options = [] if method == "default" else guided(work)
    before = snapshot(work)
    result = Run(["fill", *source, out, *options], work, tmp_path)
    assert result.wait() == 0, result.output
    assert "Traceback" not in result.output
    filled = read_disparity(out)
    assert filled.shape == size and (filled > 0).all()
    assert without(snapshot(work), "filled.png") == before


def test_a_tree_with_a_one_pixel_wide_frame_is_filled(work, tmp_path):
    root = work / "stereo"
    write_tiny_tree(root, {"test": 2})  # with right views: the default reads them
    narrow = Frame("test", "city0", 0, 9)
    codes = np.zeros((200, 1), np.uint16)
    codes[::2] = 3 * 256 + 1
    view = np.random.default_rng(2).integers(0, 256, (200, 1, 3), dtype=np.uint8)
    for kind, image in (("disparity", codes), ("leftImg8bit", view), ("rightImg8bit", view)):
        write_png(frame_path(root, kind, narrow), image)
    for options in ([], guided(work)):
        out = work / f"out{len(options)}"
        result = Run(["fill", root, out, *options], work, tmp_path)
        assert result.wait() == 0, result.output
        assert len(list(out.rglob("*_disparity.png"))) == 3


# ------------------------------------------------------------------ 10. export sizes beyond use


@pytest.mark.parametrize(
    "size", [["--width", "99999999999"], ["--width", "20000", "--height", "20000"]]
)
def test_export_onnx_refuses_a_size_beyond_the_limit(work, tmp_path, size):
    out = work / "big.onnx"
    before = snapshot(work)
    argv = ["export-onnx", work / "models" / "completion.pt", out, *size]
    refused(Run(argv, work, tmp_path), 2, out, "is beyond the limit of 8192 px a side")
    assert snapshot(work) == before


# -------------------------------------------------------------------------------- the cluster

distributed = pytest.importorskip("distributed")


def write_decoy(root: Path) -> None:
    """What a worker started in another folder sees under the same relative names."""
    write_tiny_tree(root / "cityscapes", {"val": 2, "test": 2}, with_right=False)
    for path in (root / "cityscapes").rglob("*_disparity.png"):
        write_png(path, tiny_frame_arrays(99)[1])  # other maps
    torch.manual_seed(5)
    args: dict[str, Any] = {"in_channels": 3, "out_channels": 1, "base_width": 4, "depth": 2}
    args["separable"] = False
    save_tiny_checkpoint(
        root / "models" / "unet.pt", UNet(**args), LOOP_KIND, args, MODEL_SIZE, 9.0
    )
    save(root / "models" / "completion.pt", COMPLETION_KIND, MODEL_ARGS | {"base_width": 8})


# the tests of the module's cluster share one worker, so it starts once
SHARED_CLUSTER = pytest.mark.xdist_group("cluster_round3")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two worker processes started in a folder holding another tree and other checkpoints
    under the names the cases use (relative paths opened there read those)."""
    decoy = tmp_path_factory.mktemp("worker_folder")
    write_decoy(decoy)
    here = os.getcwd()
    os.chdir(decoy)
    try:
        local = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
    finally:
        os.chdir(here)
    with local:
        yield local.scheduler_address


def two_runs(work, tmp_path, argv_of, cluster, threads=DRIVER_THREADS) -> tuple[dict, dict]:
    """The outputs of ``argv_of(OUTPUT)`` run here and through ``cluster``, both with the same
    torch thread count and relative paths."""
    outputs = {}
    for name, where in (("local", []), ("remote", ["--cluster", cluster])):
        result = Run([*argv_of(Path(name)), *where], work, tmp_path / "logs", threads=threads)
        assert result.wait() == 0, result.output
        outputs[name] = snapshot(work / name)
    return outputs["local"], outputs["remote"]


@SHARED_CLUSTER
@pytest.mark.parametrize(
    "options",
    [
        ["--method", "background"],
        ["--model", "models/completion.pt"],
        ["--model", "models/unet.pt", "--method", "loop"],
    ],
    ids=["background", "completion", "loop"],
)
def test_cluster_fills_the_drivers_files_with_its_thread_count(work, tmp_path, cluster, options):
    """Relative paths, a worker in another folder: the driver's tree and checkpoint, filled
    byte for byte as here with the driver's torch threads."""

    def argv(out):
        return ["fill", "cityscapes", out, *options]

    local, remote = two_runs(work, tmp_path, argv, cluster)
    assert remote == local and len(local) > 4
    with distributed.Client(cluster) as client:
        assert DRIVER_THREADS in client.run(torch.get_num_threads).values()


@SHARED_CLUSTER
def test_cluster_predict_is_the_local_predict_with_the_drivers_checkpoint(work, tmp_path, cluster):
    def argv(out):
        return ["predict", "cityscapes", out, "--loop-model", "models/unet.pt"]

    local, remote = two_runs(work, tmp_path, argv, cluster)
    assert remote == local and len(local) > 4


@SHARED_CLUSTER
def test_a_worker_that_sees_another_checkpoint_refuses(work, tmp_path, cluster):
    """The same absolute path holding other bytes on a worker (here: the file changed after the
    driver hashed it)."""
    from depthloop.command.cluster import (
        WorkerTask,
        fill_function,
        process_frame,
        task_for_workers,
    )
    from depthloop.command.fillers import FillerOptions

    checkpoint = work / "models" / "completion.pt"
    task = task_for_workers(WorkerTask(fill_function, (FillerOptions("completion", checkpoint),)))
    save(checkpoint, COMPLETION_KIND, MODEL_ARGS | {"base_width": 8})
    job = Job(frame_path(tree(work), "disparity", FIRST), None, Path("x.png"))
    with distributed.Client(cluster) as client:
        future = client.submit(process_frame, task, job, tmp_path, None, pure=False)
        with pytest.raises(DepthloopError, match="differs on the Dask worker .* the driver"):
            future.result()


def heavy_tree(root: Path, count: int, bad: int) -> Path:
    """``count`` frames of 512x256, frame ``bad`` of them not a PNG."""
    for index in range(count):
        frame = Frame("test", "city0", 0, index)
        rgb, measured, _ = tiny_frame_arrays(index, 512, 256)
        write_png(frame_path(root, "leftImg8bit", frame), rgb)
        if index == bad:
            path = frame_path(root, "disparity", frame)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"GIF89a")
        else:
            write_png(frame_path(root, "disparity", frame), measured)
    return root


@SHARED_CLUSTER
def test_a_failed_cluster_fill_leaves_no_temporary_behind(work, tmp_path, cluster):
    source = heavy_tree(work / "heavy", 24, bad=1)
    before = snapshot(work)
    argv = ["fill", source, work / "out", "--method", "ip_basic", "--cluster", cluster]
    bad = frame_path(source, "disparity", Frame("test", "city0", 0, 1))
    refused(Run(argv, work, tmp_path), 2, bad, "wrong signature")
    time.sleep(5)  # what a worker still running would write meanwhile
    assert snapshot(work) == before
    assert temporaries(work) == []


@pytest.mark.parametrize("address", ["not an address", "tcp://", "http://127.0.0.1:8786"])
def test_an_address_dask_cannot_use_is_a_clear_error(work, tmp_path, address):
    before = snapshot(work)
    argv = ["fill", tree(work), work / "out", "--method", "nearest", "--cluster", address]
    result = Run(argv, work, tmp_path)
    assert result.wait() == 2, result.output
    assert "Traceback" not in result.output, result.output
    assert result.last_line.startswith(f"depthloop: error: --cluster {address}: "), result.last_line
    assert "tcp://HOST:PORT" in result.last_line
    assert snapshot(work) == before


def short_worker_wait() -> None:
    """``setup``: stop after 2 s without a worker."""
    import depthloop.command.cluster

    depthloop.command.cluster.NO_WORKER_TIMEOUT_S = 2


def test_a_cluster_without_workers_stops_with_an_error(work, tmp_path):
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=":0") as empty:
        before = snapshot(work)
        argv = ["fill", tree(work), work / "out", "--method", "nearest"]
        result = Run(
            [*argv, "--cluster", empty.scheduler_address], work, tmp_path, setup=short_worker_wait
        )
        refused(result, 2, f"--cluster {empty.scheduler_address}", "no Dask worker left for 2 s")
        assert "waiting up to 2 s" in result.output
        assert snapshot(work) == before


def test_the_only_worker_leaving_mid_fill_stops_with_an_error(work, tmp_path):
    source = heavy_tree(work / "heavy", 40, bad=-1)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as single:
        before = snapshot(work)
        argv = ["fill", source, work / "out", "--method", "ip_basic"]
        result = Run(
            [*argv, "--cluster", single.scheduler_address], work, tmp_path, setup=short_worker_wait
        )
        deadline = time.monotonic() + CASE_TIMEOUT_S
        while not any(work.glob(f"{TMP_PREFIX}out.*/**/*.png")) and time.monotonic() < deadline:
            time.sleep(0.05)
        single.scale(0)  # the worker goes, its frames unfinished
        refused(result, 2, f"--cluster {single.scheduler_address}", "no Dask worker left")
        assert snapshot(work) == before
