"""What the driver sends to Dask workers (``depthloop.command.cluster``), without a cluster."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import torch

from depthloop.command.cluster import (
    WorkerTask,
    checked_address,
    fill_function,
    job_for_workers,
    predict_function,
    task_for_workers,
)
from depthloop.command.fillers import FillerOptions
from depthloop.command.frame_jobs import Job
from depthloop.errors import DepthloopError


def test_a_task_travels_with_resolved_paths_their_hashes_threads_and_device(tmp_path, monkeypatch):
    checkpoint = tmp_path / "models" / "g.pt"
    checkpoint.parent.mkdir()
    checkpoint.write_bytes(b"weights")
    monkeypatch.chdir(tmp_path)
    torch.set_num_threads(3)
    options = FillerOptions("guided", Path("models/../models/g.pt"))
    sent = task_for_workers(WorkerTask(fill_function, (options,)))
    assert sent.args == (FillerOptions("guided", checkpoint, device="cpu"),)
    assert sent.files == ((str(checkpoint), hashlib.sha256(b"weights").hexdigest()),)
    assert sent.threads == 3
    predict = task_for_workers(WorkerTask(predict_function, (Path("models/g.pt"), "auto")))
    assert predict.args == (checkpoint, "cpu")
    classical = task_for_workers(WorkerTask(fill_function, (FillerOptions("nearest"),)))
    assert classical.args[0].name == "nearest" and classical.files == ()


def test_a_job_travels_with_resolved_inputs_and_its_relative_output(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    job = Job(Path("t/d.png"), Path("t/l.png"), Path("disparity/x.png"), Path("t/r.png"))
    sent = job_for_workers(job)
    assert (sent.disparity, sent.rgb, sent.right) == tuple(
        tmp_path / "t" / name for name in ("d.png", "l.png", "r.png")
    )
    assert sent.output == Path("disparity/x.png")
    kitti = Job(Path("k/d.png"), None, Path("disp_occ_0/x.png"), None, "kitti", Path("k/c.txt"))
    sent = job_for_workers(kitti)
    assert (sent.format, sent.calibration) == ("kitti", tmp_path / "k" / "c.txt")


@pytest.mark.parametrize(
    ("address", "problem"),
    [
        ("not an address", "not a Dask address"),
        ("tcp://", "not a Dask address"),
        ("http://127.0.0.1:8786", "Dask does not speak http://"),
        ("tcp://127.0.0.1:port", "not a Dask address"),
    ],
)
def test_an_address_dask_cannot_use_is_refused_before_connecting(address, problem):
    pytest.importorskip("distributed")
    with pytest.raises(DepthloopError, match=problem) as refused:
        checked_address(address)
    assert "tcp://HOST:PORT" in str(refused.value)


def test_a_dask_address_passes():
    pytest.importorskip("distributed")
    assert checked_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert checked_address("127.0.0.1:8786") == "127.0.0.1:8786"
