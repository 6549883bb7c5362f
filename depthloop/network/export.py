"""Export a U-Net checkpoint to ONNX at a fixed image size, checked against torch before use.

The U-Net decides its padding in Python from the input size, so the traced graph holds for the
exported height and width only; the batch axis stays dynamic. The file carries the checkpoint's
kind, target scale and sizes as ONNX metadata, so a runtime needs nothing else to use it.
"""

from __future__ import annotations

import copy
import io
import json
import threading
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from depthloop.errors import file_error
from depthloop.io.atomic import atomic_file
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    GUIDED_KIND,
    LOOP_KIND,
    LoadedModel,
    load_any_checkpoint,
)
from depthloop.network.summed_skips import summed_skips

EXPORTABLE_KINDS = (COMPLETION_KIND, LOOP_KIND, GUIDED_KIND)
OPSET = 17  # the TorchScript exporter's well-tested opset; onnxruntime >= 1.14 runs it
INPUT_NAME = "input"
OUTPUT_NAME = "output"  # network units: multiply by metadata target_scale for disparity px
BATCH_AXIS = "batch"  # the name of the input's and output's first axis, the only dynamic one
CHECK_ATOL = 1e-4  # largest |onnxruntime - torch| accepted, in network output units
CHECK_BATCH = 2  # checks the dynamic batch axis as well as the values
CHECK_SEED = 0
# the largest export: 8192 px a side and 4096 x 4096 pixels in all (8x a 2048x1024 Cityscapes
# frame). The check runs torch and onnxruntime on CHECK_BATCH inputs of that size, whose first
# activations alone take base_width x 2 x 4 bytes a pixel (about 4 GB at this limit for a
# base width of 32); a larger size fails for memory, not for a reason the user can act on
MAX_EXPORT_SIDE_PX = 8192
MAX_EXPORT_PIXELS = 4096 * 4096


def load_exportable(path: str | Path) -> LoadedModel:
    """Load a completion or loop U-Net checkpoint, whichever ``path`` holds."""
    return load_any_checkpoint(path, EXPORTABLE_KINDS)


def metadata(loaded: LoadedModel, width: int, height: int) -> dict[str, str]:
    """ONNX metadata of an export: what the input means and how to scale the output."""
    return {
        "kind": loaded.kind,
        "target_scale": repr(loaded.target_scale),
        "input_width": str(width),
        "input_height": str(height),
        "trained_width": str(loaded.input_size[0]),
        "trained_height": str(loaded.input_size[1]),
        "in_channels": str(loaded.model_args["in_channels"]),
        "use_rgb": json.dumps(bool(loaded.extra.get("use_rgb", False))),
        "model_args": json.dumps(loaded.model_args, sort_keys=True),
    }


def read_metadata(path: str | Path) -> dict[str, str]:
    """The metadata ``export_onnx`` stored in an ONNX file."""
    model = onnx.load(str(path), load_external_data=False)
    return {prop.key: prop.value for prop in model.metadata_props}


def ort_session(model: str | Path | bytes, threads: int | None = None) -> ort.InferenceSession:
    """A CPU onnxruntime session of an ONNX file or its bytes; ``threads`` sets the intra-op
    pool (None: runtime default)."""
    options = ort.SessionOptions()
    # no busy-waiting between runs: the threads that read, prepare and write frames need the
    # cores while the network is idle
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads is not None:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    return ort.InferenceSession(
        model if isinstance(model, bytes) else str(model),
        options,
        providers=["CPUExecutionProvider"],
    )


def run_onnx_raw(session: ort.InferenceSession, batch: np.ndarray) -> np.ndarray:
    """Raw network output (N, C_out, H, W) for a float32 (N, C, H, W) batch."""
    (out,) = session.run([OUTPUT_NAME], {INPUT_NAME: np.ascontiguousarray(batch, np.float32)})
    return out


def run_onnx(session: ort.InferenceSession, batch: np.ndarray, target_scale: float) -> np.ndarray:
    """Network output for a float32 (N, C, H, W) batch, in disparity pixels (N, H, W)."""
    return run_onnx_raw(session, batch)[:, 0] * np.float32(target_scale)


# torch.onnx.export keeps its state in module globals and catch_warnings swaps the process's
# warning filters: two threads exporting at once fail, so the exports of a process take turns
_EXPORT_TURN = threading.Lock()


def onnx_bytes(model: torch.nn.Module, shape: tuple[int, ...]) -> bytes:
    """``model`` traced to an ONNX graph (opset ``OPSET``) for (N, *shape) inputs, N dynamic;
    a U-Net as ``summed_skips`` rewrites it (the same function without the concatenations).
    Safe to call from several threads (they take turns)."""
    plain = torch.contiguous_format
    # the decoder's concatenations as sums (faster in onnxruntime), on a copy
    # torch's stub omits Module.to(memory_format=...), which its docs and code accept
    model = summed_skips(model).cpu().to(memory_format=plain)  # type: ignore[call-overload]
    buffer = io.BytesIO()
    # no_grad: the trace runs the network once at the full size, and with autograd on every
    # activation is kept for a backward that never comes, raising the trace's peak memory;
    # the graph is the same byte for byte
    with _EXPORT_TURN, warnings.catch_warnings(), torch.no_grad():
        # the fixed-size trace is intended (see the module docstring); say nothing about it
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (torch.zeros((1, *shape)),),
            buffer,  # type: ignore[arg-type]  # the stub omits the file objects export takes
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: BATCH_AXIS}, OUTPUT_NAME: {0: BATCH_AXIS}},
        )
    return _with_batch_axis_named(buffer.getvalue())


def _with_batch_axis_named(data: bytes) -> bytes:
    """The ONNX graph ``data`` with its shapes inferred and every activation's first axis
    named ``BATCH_AXIS``.

    ONNX's shape inference loses the batch axis's name at each Resize (the decoder's
    upsampling), so ONNX Runtime cannot show that the two inputs of a decoder block's ``Sum``
    (``summed_skips``) have one shape, and runs each sum and its ReLU as passes of their own
    instead of inside the convolution before them, which is slower (``python -m
    tools.network_speed`` times both). Every activation of a U-Net is (batch, C, H, W)."""
    graph = onnx.shape_inference.infer_shapes(onnx.load_from_string(data))
    for value in graph.graph.value_info:
        dims = value.type.tensor_type.shape.dim
        if len(dims) == 4 and dims[0].HasField("dim_param"):
            dims[0].dim_param = BATCH_AXIS
    return graph.SerializeToString()


def _torch_reference(model: torch.nn.Module, batch: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return model(torch.from_numpy(batch)).numpy()


def check_export_size(path: str | Path, width: int, height: int) -> None:
    """Refuse, before anything is allocated, an export size that is not positive or beyond
    ``MAX_EXPORT_SIDE_PX`` a side or ``MAX_EXPORT_PIXELS`` in all."""
    if width < 1 or height < 1:
        raise file_error(path, f"export size {width}x{height}: give a positive width and height")
    if max(width, height) > MAX_EXPORT_SIDE_PX or width * height > MAX_EXPORT_PIXELS:
        raise file_error(
            path,
            f"export size {width}x{height} is beyond the limit of {MAX_EXPORT_SIDE_PX} px a side "
            f"and {MAX_EXPORT_PIXELS} pixels in all; give a smaller --width / --height (a "
            "2048x1024 frame fits)",
        )


def export_onnx(
    loaded: LoadedModel, path: str | Path, width: int, height: int, *, replace: bool = True
) -> float:
    """Write ``loaded``'s network as ONNX for ``width`` x ``height`` inputs; return the max
    |onnxruntime - torch| of the check. Nothing is written if the check fails; an existing
    ``path`` is kept unless ``replace``."""
    check_export_size(path, width, height)
    path = Path(path)
    # a private copy in plain layout: run_network may have made the caller's channels_last
    plain = torch.contiguous_format
    # torch's stub omits Module.to(memory_format=...), which its docs and code accept
    model = copy.deepcopy(loaded.model).cpu().to(memory_format=plain).eval()  # type: ignore[call-overload]
    channels = loaded.model_args["in_channels"]
    generator = np.random.default_rng(CHECK_SEED)
    sample = generator.random((CHECK_BATCH, channels, height, width), dtype=np.float32)
    with atomic_file(path, replace=replace, marker=True) as tmp:
        tmp.write_bytes(onnx_bytes(model, sample.shape[1:]))
        graph = onnx.load(str(tmp))
        onnx.helper.set_model_props(graph, metadata(loaded, width, height))
        onnx.checker.check_model(graph)
        onnx.save(graph, str(tmp))
        ort_out = ort_session(tmp).run([OUTPUT_NAME], {INPUT_NAME: sample})[0]
        difference = float(np.abs(ort_out - _torch_reference(model, sample)).max())
        if not difference <= CHECK_ATOL:
            raise file_error(
                path,
                f"not written: onnxruntime differs from torch by {difference:.3g} "
                f"(> {CHECK_ATOL}) at {width}x{height}",
            )
    return difference
