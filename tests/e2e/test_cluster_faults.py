"""The command over a Dask cluster: workers started in another folder fill and predict the
driver's files (relative paths, its checkpoint, its torch thread count) byte for byte as a local
run does; a worker that sees another checkpoint, a frame that fails, an address Dask cannot use,
a cluster without workers and the only worker leaving mid-fill each stop the run with one line,
nothing written and no temporary left. Each case runs ``depthloop`` in a forked process against
local Dask clusters started here.
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path
from typing import Any

import pytest
import torch

from depthloop.command.frame_jobs import Job
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import Frame, frame_path, write_png
from depthloop.io.temporaries import TMP_PREFIX
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND
from depthloop.network.unet import UNet
from tests.helpers import (
    FIRST,
    MODEL_ARGS,
    MODEL_SIZE,
    ForkedRun,
    assert_refused,
    forkserver,
    save_tiny_checkpoint,
    save_tiny_model,
    snapshot,
    temporaries,
    tiny_frame_arrays,
    tree,
    write_tiny_tree,
)

CASE_TIMEOUT_S = 90  # a cluster's start: more than the default
FORKSERVER = forkserver(["depthloop.cli", "tests.helpers", "test_cluster_faults"])

distributed = pytest.importorskip("distributed")
Run = functools.partial(ForkedRun, FORKSERVER, CASE_TIMEOUT_S)


DRIVER_THREADS = 3  # torch threads of a run: neither a Dask worker's 1 nor this machine's default


# ------------------------------------------------- the driver's files, on workers elsewhere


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
    save_tiny_model(
        root / "models" / "completion.pt", COMPLETION_KIND, MODEL_ARGS | {"base_width": 8}
    )


# the tests of the module's cluster share one worker, so it starts once
SHARED_CLUSTER = pytest.mark.xdist_group("cluster_faults")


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


# ----------------------------------------------------------------------------------- faults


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
    save_tiny_model(checkpoint, COMPLETION_KIND, MODEL_ARGS | {"base_width": 8})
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
    assert_refused(Run(argv, work, tmp_path), 2, bad, "wrong signature")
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
        assert_refused(
            result, 2, f"--cluster {empty.scheduler_address}", "no Dask worker left for 2 s"
        )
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
        assert_refused(result, 2, f"--cluster {single.scheduler_address}", "no Dask worker left")
        assert snapshot(work) == before
