"""Fill or predict a Cityscapes tree on a Dask cluster (``pip install -e .[cluster]``).

The same code runs on a laptop (``distributed.LocalCluster``) and on many machines (a
scheduler address): each worker process builds the frame function once (``WorkerTask``: it
loads the filler, its network and its ONNX session) and keeps it for every frame it gets.
Workers read the inputs and write each result into the output's temporary folder, so inputs
and output must be on a file system every worker sees (NFS, Lustre, a mounted bucket); the
driver checks what was written and commits the output atomically, with the same refusals,
skipped-frame report and measured-pixel guarantee as the local fill.

What travels to a worker is what the driver checked: absolute, resolved paths, the sha256 of
every file the task names (a worker that sees another checkpoint there refuses), and the
driver's torch thread count and device, which the worker uses too (a convolution's sums
depend on how its threads split them: the same count gives the local run's bytes). A worker
writes only into a temporary folder that still holds its marker and creates folders only
inside it; a failed fill cancels its frames and waits for the running ones before its
temporary is removed. With no worker connected for ``NO_WORKER_TIMEOUT_S`` the fill stops with
an error.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import hashlib
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from depthloop.command.fillers import FillerOptions, make_filler
from depthloop.command.frame_jobs import (
    FrameFunction,
    Job,
    confidence_bytes,
    frame_bytes,
    frame_warnings,
    job_path,
    read_frame,
    warn,
    write_tree,
    written_pattern,
)
from depthloop.device import pick_device
from depthloop.errors import DepthloopError, FrameProblem, file_error
from depthloop.fill.filler import NoMeasuredPixel
from depthloop.fill.inference import predict_native
from depthloop.io.temporaries import TMP_MARKER
from depthloop.network.checkpoint import LOOP_KIND, load_checkpoint

# the one command that adds Dask distributed to the README's install (the package's extra)
CLUSTER_EXTRA = "install it with pip install -e .[cluster] (from the depthloop checkout)"
CONNECT_TIMEOUT_S = 30  # how long to wait for the scheduler before giving up
# how long a fill waits with no worker connected to the scheduler before it stops: a nanny
# restarts a killed worker within seconds and a batch scheduler may take a minute to start one;
# a fill whose every worker is gone must not wait forever
NO_WORKER_TIMEOUT_S = 120
WATCH_INTERVAL_S = 1.0  # how often the driver looks at its frames and at the workers
# how long a failed fill waits for the frames still running on workers before it removes its
# temporary folder (a frame takes seconds; a worker stuck longer gets no folder to write into)
DRAIN_TIMEOUT_S = 60
HASH_CHUNK_BYTES = 1 << 20
SHARED_FILES_FIX = (
    "--cluster needs INPUT, OUTPUT and the checkpoint on a file system every worker sees at the "
    "same path (NFS, Lustre, a mounted bucket)"
)


@dataclass(frozen=True)
class WorkerTask:
    """``build(*args)`` -> the frame function a worker applies to its frames; a module-level
    ``build`` and plain ``args`` travel to the workers by value and compare equal there.

    ``files``: (path, sha256) of each file ``args`` names, checked on the worker before it
    builds; ``threads``: the torch thread count the worker runs with (None: its own share).
    """

    build: Callable[..., FrameFunction]
    args: tuple
    files: tuple[tuple[str, str], ...] = ()
    threads: int | None = None

    def function(self) -> FrameFunction:
        return self.build(*self.args)


def fill_function(options: FillerOptions) -> FrameFunction:
    """``make_filler(options).fill``: a fill on a worker."""
    return make_filler(options).fill


def predict_function(loop_model: Path, device: str) -> FrameFunction:
    """``(codes, rgb) -> predicted codes`` of a loop checkpoint at the frame's resolution."""
    loaded = load_checkpoint(loop_model, LOOP_KIND)
    chosen = pick_device(device, "--device")
    return lambda _, rgb: predict_native(loaded, None, rgb, chosen)


def file_sha256(path: Path) -> str:
    """The sha256 of a file's bytes, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for chunk in iter(lambda: file.read(HASH_CHUNK_BYTES), b""):
            digest.update(chunk)
    return digest.hexdigest()


def task_for_workers(task: WorkerTask) -> WorkerTask:
    """``task`` as the workers get it: each path argument absolute and resolved (a filler's
    options too: ``FillerOptions.for_workers``), the sha256 of each file among them, this
    process's torch thread count, and ``auto`` as the device it stands for here (a worker with
    a GPU runs what a CPU driver ran, the same bytes)."""
    here = pick_device("auto").type
    args: list = []
    for arg in task.args:
        if isinstance(arg, FillerOptions):
            arg = arg.for_workers(here)
        elif isinstance(arg, Path):
            arg = arg.resolve()
        args.append(here if task.build is predict_function and arg == "auto" else arg)
    paths = [
        path
        for arg in args
        for path in (arg.files() if isinstance(arg, FillerOptions) else (arg,))
        if isinstance(path, Path) and path.is_file()
    ]
    files = tuple((str(path), file_sha256(path)) for path in paths)
    threads = torch.get_num_threads()
    return dataclasses.replace(task, args=tuple(args), files=files, threads=threads)


def job_for_workers(job: Job) -> Job:
    """``job`` with its input paths absolute and resolved (its output stays relative)."""

    def resolved(path: Path | None) -> Path | None:
        return None if path is None else path.resolve()

    return dataclasses.replace(
        job,
        disparity=resolved(job.disparity),
        rgb=resolved(job.rgb),
        right=resolved(job.right),
        calibration=resolved(job.calibration),
    )


def _worker_name() -> str:
    from distributed import get_worker

    return get_worker().address


def check_files(task: WorkerTask) -> None:
    """Refuse to build ``task`` on a worker that does not see the driver's files."""
    for name, digest in task.files:
        path = Path(name)
        if not path.is_file():
            raise file_error(
                path, f"not found on the Dask worker {_worker_name()}; {SHARED_FILES_FIX}"
            )
        if file_sha256(path) != digest:
            raise file_error(
                path,
                f"differs on the Dask worker {_worker_name()} from the file the driver checked "
                f"(sha256 {digest[:12]}...); {SHARED_FILES_FIX}",
            )


_BUILT: dict[WorkerTask, FrameFunction] = {}  # per worker process: each task's function, once
# per worker process: how many frames are being processed into each temporary folder
_RUNNING: collections.Counter[str] = collections.Counter()
_RUNNING_LOCK = threading.Lock()


def _worker_function(task: WorkerTask) -> FrameFunction:
    if task not in _BUILT:
        check_files(task)
        _BUILT[task] = task.function()
    return _BUILT[task]


def _use_threads(task: WorkerTask) -> None:
    """The driver's torch thread count (the local run's sums); without one, the worker's own
    share of the cores, so n workers on one machine do not oversubscribe it."""
    from distributed import get_worker

    threads = task.threads or max(1, get_worker().state.nthreads)
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def running_frames(root: str) -> int:
    """On a worker: how many frames it is processing into the temporary folder ``root``."""
    with _RUNNING_LOCK:
        return _RUNNING[root]


@contextlib.contextmanager
def _running(root: Path) -> Iterator[None]:
    with _RUNNING_LOCK:
        _RUNNING[str(root)] += 1
    try:
        yield
    finally:
        with _RUNNING_LOCK:
            _RUNNING[str(root)] -= 1


def folder_inside(root: Path, relative: Path) -> Path:
    """The folder of ``root / relative``, creating folders below ``root`` only: ``root`` must
    be a live temporary (it holds ``TMP_MARKER``), never made again once the driver removed it."""
    if not (root / TMP_MARKER).is_file():
        raise file_error(
            root,
            f"the output's temporary folder is not there (on the Dask worker {_worker_name()}): "
            f"the fill stopped, or {SHARED_FILES_FIX}",
        )
    folder = root
    for part in relative.parent.parts:
        folder = folder / part
        with contextlib.suppress(FileExistsError):
            folder.mkdir()  # FileNotFoundError if ``root`` went meanwhile: nothing is made
    return folder


def write_inside(root: Path, relative: Path, data: bytes) -> None:
    """Write ``data`` to ``root / relative`` (``folder_inside``)."""
    path = folder_inside(root, relative) / relative.name
    try:
        with open(path, "wb") as file:
            file.write(data)
    except OSError as error:  # a failed write names no file: this one, for the driver's message
        if error.filename is not None or error.errno is None:
            raise
        raise OSError(error.errno, error.strerror, str(path)) from None


def process_frame(
    task: WorkerTask, job: Job, root: Path, confidence_root: Path | None
) -> Path | list[str]:
    """On a worker: write ``task``'s result for ``job`` to ``root / job.output`` (and its
    confidence under ``confidence_root``); return the job's map if it has no measured pixel
    (nothing is written for it), else the frame's warnings (``frame_warnings``)."""
    with _running(root):
        _use_threads(task)
        function = _worker_function(task)
        for path in filter(None, (job.disparity, job.rgb, job.right)):
            if not path.is_file():
                raise file_error(
                    path, f"not found on the Dask worker {_worker_name()}; {SHARED_FILES_FIX}"
                )
        try:
            inputs, written = read_frame(job)
            result: Any = function(*inputs)  # codes or a FilledFrame
        except NoMeasuredPixel:
            assert job.disparity is not None, "only a disparity map lacks a measured pixel"
            return job.disparity
        except FrameProblem as error:
            raise file_error(job_path(job), str(error)) from None
        write_inside(root, job.output, frame_bytes(result, written))  # in the map's format
        if confidence_root is not None:
            write_inside(confidence_root, job.output, confidence_bytes(result, written))
    return frame_warnings(job, result)


def checked_address(address: str) -> str:
    """``address`` if Dask can connect to it (a known protocol, a host and a port); else a
    clear error."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import backends

    example = "give the scheduler's address as tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    try:
        scheme, location = parse_address(address)
        if scheme != "inproc":
            parse_host_port(location)
    except ValueError as error:
        raise DepthloopError(
            f"--cluster {address}: not a Dask address ({error}); {example}"
        ) from None
    if scheme not in backends:
        known = ", ".join(f"{name}://" for name in sorted(backends))
        raise DepthloopError(
            f"--cluster {address}: Dask does not speak {scheme}:// (it knows {known}); {example}"
        )
    return address


def connect(address: str):
    """A Dask client of the scheduler at ``address``; a clear error without the extra."""
    try:
        from distributed import Client
    except ImportError:
        raise DepthloopError(f"--cluster needs Dask distributed: {CLUSTER_EXTRA}") from None
    checked_address(address)
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, ValueError) as error:
        raise DepthloopError(f"--cluster {address}: no Dask scheduler there ({error})") from None


def _results(client, futures: list, address: str) -> list:
    """The futures' results; the first frame's error as soon as it comes, and an error once
    no worker has been connected for ``NO_WORKER_TIMEOUT_S``."""
    from distributed import KilledWorker, wait

    without_workers_since = None
    while True:
        try:
            wait(futures, timeout=WATCH_INTERVAL_S)
        except TimeoutError:
            pass
        failed = [future for future in futures if future.status == "error"]
        if failed:
            try:
                failed[0].result()
            except KilledWorker as error:
                raise DepthloopError(
                    f"--cluster {address}: a frame's task killed Dask workers ({error}); see "
                    "the workers' logs (memory?), or run without --cluster"
                ) from None
        if all(future.done() for future in futures):
            return client.gather(futures)
        if client.nthreads():
            without_workers_since = None
            continue
        if without_workers_since is None:
            without_workers_since = time.monotonic()
            print(
                f"depthloop: no Dask worker at {address}; waiting up to {NO_WORKER_TIMEOUT_S} s "
                "for one",
                file=sys.stderr,
            )
        elif time.monotonic() - without_workers_since >= NO_WORKER_TIMEOUT_S:
            raise DepthloopError(
                f"--cluster {address}: no Dask worker left for {NO_WORKER_TIMEOUT_S} s; "
                f"{sum(future.done() for future in futures)} of {len(futures)} frames were done "
                "and none was kept; start workers (dask worker ADDRESS) and run again"
            )


def _drain(client, futures: list, roots: list[Path]) -> None:
    """Cancel the frames not started and wait (up to ``DRAIN_TIMEOUT_S``) until no worker is
    processing a frame into ``roots``, so none writes there once the driver removed them."""
    with contextlib.suppress(Exception):  # a scheduler gone too: nothing can be asked
        client.cancel(futures)
    deadline = time.monotonic() + DRAIN_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            counts = [client.run(running_frames, str(root)) for root in roots]
        except Exception:  # the scheduler or the workers are gone: nothing runs there
            return
        if not any(sum(count.values()) for count in counts):
            return
        time.sleep(WATCH_INTERVAL_S / 10)


def write_jobs_on_cluster(
    address: str,
    jobs: list[Job],
    output: Path,
    task: WorkerTask,
    replace: bool,
    confidence: Path | None = None,
) -> list[str]:
    """``write_jobs`` of a tree with each frame processed by a worker of the Dask scheduler at
    ``address``; the output is byte for byte the local one, the warnings the local ones."""
    sent_task = task_for_workers(task)
    sent_jobs = [job_for_workers(job) for job in jobs]

    def process(tmp: Path, confidence_tmp: Path | None) -> tuple[list[Path], list[str]]:
        roots = [tmp.resolve(), *([] if confidence_tmp is None else [confidence_tmp.resolve()])]
        confidence_root = roots[1] if confidence_tmp is not None else None
        with connect(address) as client:
            count = len(sent_jobs)
            futures = client.map(
                process_frame,
                [sent_task] * count,
                sent_jobs,
                [roots[0]] * count,
                [confidence_root] * count,
                pure=False,
            )
            try:
                results = _results(client, futures, address)
            except BaseException:
                _drain(client, futures, roots)
                raise
            warnings = [line for result in results if isinstance(result, list) for line in result]
            warn(warnings)
            return [result for result in results if isinstance(result, Path)], warnings

    return write_tree(len(jobs), output, replace, confidence, process, written_pattern(jobs))
