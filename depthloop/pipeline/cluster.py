"""Fill or predict a Cityscapes tree on a Dask cluster (``pip install depthloop[cluster]``).

The same code runs on a laptop (``distributed.LocalCluster``) and on many machines (a
scheduler address): each worker process builds the frame function once (``WorkerTask``: it
loads the filler, its network and its ONNX session) and keeps it for every frame it gets.
Workers read the inputs and write each result into the output's temporary folder, so inputs
and output must be on a file system every worker sees (NFS, Lustre, a mounted bucket); the
driver checks what was written and commits the output atomically, with the same refusals,
skipped-frame report and measured-pixel guarantee as the local fill.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from depthloop.device import pick_device
from depthloop.errors import DepthloopError
from depthloop.fill.filler import NoMeasuredPixel, make_filler
from depthloop.fill.inference import predict_native
from depthloop.network.checkpoint import LOOP_KIND, load_checkpoint
from depthloop.pipeline.frame_jobs import FrameFunction, Job, read_inputs, write_frame, write_tree

CLUSTER_EXTRA = "pip install 'depthloop[cluster]' (Dask distributed)"
CONNECT_TIMEOUT_S = 30  # how long to wait for the scheduler before giving up


@dataclass(frozen=True)
class WorkerTask:
    """``build(*args)`` -> the frame function a worker applies to its frames; a module-level
    ``build`` and plain ``args`` travel to the workers by value and compare equal there."""

    build: Callable[..., FrameFunction]
    args: tuple

    def function(self) -> FrameFunction:
        return self.build(*self.args)


def fill_function(*recipe) -> FrameFunction:
    """``make_filler(*recipe).fill``: a fill on a worker."""
    return make_filler(*recipe).fill


def predict_function(loop_model: Path, device: str) -> FrameFunction:
    """``(codes, rgb) -> predicted codes`` of a loop checkpoint at the frame's resolution."""
    loaded = load_checkpoint(loop_model, LOOP_KIND)
    chosen = pick_device(device, "--device")
    return lambda _, rgb: predict_native(loaded, None, rgb, chosen)


_BUILT: dict[WorkerTask, FrameFunction] = {}  # per worker process: each task's function, once


def _worker_function(task: WorkerTask) -> FrameFunction:
    if task not in _BUILT:
        from distributed import get_worker

        # the worker's own share of the cores: n workers on one machine do not oversubscribe it
        torch.set_num_threads(max(1, get_worker().state.nthreads))
        _BUILT[task] = task.function()
    return _BUILT[task]


def process_frame(task: WorkerTask, job: Job, output: Path, confidence: Path | None) -> Path | None:
    """On a worker: write ``task``'s result for ``job`` to ``output`` (and ``confidence``);
    return the job's map if it has no measured pixel (nothing is written for it)."""
    function = _worker_function(task)
    try:
        result = function(*read_inputs(job))
    except NoMeasuredPixel:
        return job.disparity
    write_frame(result, output, confidence)
    return None


def connect(address: str):
    """A Dask client of the scheduler at ``address``; a clear error without the extra."""
    try:
        from distributed import Client
    except ImportError:
        raise DepthloopError(f"--cluster needs Dask distributed: {CLUSTER_EXTRA}") from None
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
    except OSError as error:
        raise DepthloopError(f"--cluster {address}: no Dask scheduler there ({error})") from None


def write_jobs_on_cluster(
    address: str,
    jobs: list[Job],
    output: Path,
    task: WorkerTask,
    replace: bool,
    confidence: Path | None = None,
) -> None:
    """``write_jobs`` of a tree with each frame processed by a worker of the Dask scheduler at
    ``address``; the output is byte for byte the local one."""

    def process(tmp: Path, confidence_tmp: Path | None) -> list[Path]:
        with connect(address) as client:
            futures = client.map(
                process_frame,
                [task] * len(jobs),
                jobs,
                [tmp.resolve() / job.output for job in jobs],
                [
                    None if confidence_tmp is None else confidence_tmp.resolve() / job.output
                    for job in jobs
                ],
                pure=False,
            )
            return [path for path in client.gather(futures) if path is not None]

    write_tree(len(jobs), output, replace, confidence, process)
