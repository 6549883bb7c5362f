"""Run a network on one input array at a time: ONNX Runtime on CPU where it is installed (the
faster CPU runtime, ``docs/speed.md``), torch otherwise and on CUDA.

ONNX graphs of the U-Net hold one input size (``depthloop.network.export``), so a session is
traced for each size it meets and kept; a tree of same-size frames traces once, also where
several threads share the runner (a Dask worker's). A session holds its network's activations
at its size, so a runner keeps the ``MAX_SESSIONS`` sizes it used last: a tree of many sizes
traces a dropped size again (a fraction of a second) where it would otherwise grow by a
session with each size.
"""

from __future__ import annotations

import importlib.util
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
import torch

from depthloop.errors import DepthloopError

RUNTIMES = ("auto", "torch", "onnxruntime")
# held to look up, trace and drop sessions, for every runner of the process: threads that meet
# a new size at once trace it once (exports take turns in any case, network/export.py)
_TRACING = threading.Lock()
MAX_SESSIONS = 4  # sessions a runner keeps, the sizes it used last


def resolve_runtime(runtime: str, device: torch.device) -> str:
    """The runtime ``auto`` stands for on ``device``, or ``runtime`` itself, checked."""
    if runtime not in RUNTIMES:
        raise DepthloopError(f"runtime {runtime!r}: give one of {', '.join(RUNTIMES)}")
    if runtime == "auto":
        available = importlib.util.find_spec("onnxruntime") is not None
        return "onnxruntime" if device.type == "cpu" and available else "torch"
    if runtime == "onnxruntime" and device.type != "cpu":
        raise DepthloopError(
            f"the onnxruntime runtime runs on the CPU, not on {device}; give --device cpu, or "
            "--runtime torch"
        )
    return runtime


class NetworkRunner:
    """``runner(x)``: the raw output (C_out, H, W) of ``model`` for one float32 input (C, H, W)."""

    def __init__(self, model: torch.nn.Module, device: torch.device, runtime: str = "auto"):
        self.device = device
        self.runtime = resolve_runtime(runtime, device)
        self.model = model.eval().to(device)
        if device.type == "cpu" and self.runtime == "torch":
            # channels_last runs the convolutions faster on CPU
            self.model = self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        # input shape -> onnxruntime session, the last used last
        self._sessions: OrderedDict[tuple[int, ...], Any] = OrderedDict()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.runtime == "onnxruntime":
            from depthloop.network.export import INPUT_NAME, OUTPUT_NAME

            session = self._session(x)
            batch = np.ascontiguousarray(x[None], np.float32)
            return session.run([OUTPUT_NAME], {INPUT_NAME: batch})[0][0]
        tensor = torch.from_numpy(np.ascontiguousarray(x[None])).to(self.device)
        if self.device.type == "cpu":
            tensor = tensor.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            return self.model(tensor).float()[0].cpu().numpy()

    def _session(self, x: np.ndarray) -> Any:
        """The session of ``x``'s size: kept, or traced (and the least recently used dropped
        beyond ``MAX_SESSIONS``)."""
        # imported here: onnx and onnxruntime take about a second to import
        from depthloop.network.export import onnx_bytes, ort_session

        with _TRACING:
            session = self._sessions.get(x.shape)
            if session is None:
                model = onnx_bytes(self.model, x.shape)
                session = ort_session(model, threads=torch.get_num_threads())
                self._sessions[x.shape] = session
                while len(self._sessions) > MAX_SESSIONS:
                    self._sessions.popitem(last=False)
            self._sessions.move_to_end(x.shape)
        return session
