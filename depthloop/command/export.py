"""``depthloop export-onnx`` as one call: a checkpoint written as ONNX, checked against torch."""

from __future__ import annotations

from pathlib import Path

from depthloop.command.arguments import (
    checked,
    positive_integer,
)
from depthloop.command.inputs import (
    Report,
)
from depthloop.errors import file_error
from depthloop.io.guards import check_output


def export_checkpoint(
    checkpoint: str | Path,
    output: str | Path,
    *,
    width: int | None = None,
    height: int | None = None,
    overwrite: bool = False,
) -> Report:
    """Export a checkpoint to ONNX, checked against torch before it is written.

    As ``depthloop export-onnx``: the network is traced at one ``width`` x ``height`` (the
    U-Net decides its padding from the input size; the batch axis stays dynamic), run by
    onnxruntime and by torch on the same random input, and written only if the two agree;
    the file carries the checkpoint's kind, target scale and sizes as ONNX metadata.
    onnx is imported only here (about a second), never by fill or predict.

    Args:
        checkpoint: a loop, completion or guided checkpoint depthloop wrote.
        output: the ``.onnx`` file to write (not a folder, not the checkpoint itself).
        width: the exported input width, px (default: the checkpoint's input width).
        height: the exported input height, px (default: the checkpoint's input height).
        overwrite: replace an existing ``output`` that depthloop wrote.

    Returns:
        The ``Report``: ``frames`` 1, ``method`` the checkpoint's kind, ``output``, and a
        ``summary`` naming the size and the largest onnxruntime - torch difference (network
        output units; at most ``CHECK_ATOL``).

    Raises:
        DepthloopError: a width or height that is not a positive integer or is too large, an
            output that is the checkpoint, a folder, exists (without ``overwrite``) or is not
            ``.onnx``, a missing or wrong-kind checkpoint, or onnxruntime disagreeing with
            torch; nothing is written.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import torch
        >>> import depthloop
        >>> from depthloop.network.checkpoint import LOOP_KIND, save_checkpoint
        >>> from depthloop.network.unet import UNet
        >>> tmp = tempfile.TemporaryDirectory()
        >>> # a random tiny loop U-Net, saved as the train stage saves one (yours: models/unet_5.pt)
        >>> args = {"in_channels": 3, "out_channels": 1, "base_width": 4, "depth": 2}
        >>> args["separable"] = False
        >>> _ = torch.manual_seed(0)
        >>> save_checkpoint(f"{tmp.name}/unet.pt", UNet(**args), kind=LOOP_KIND, model_args=args,
        ...                 target_scale=32.0, input_size=(32, 16), params={})
        >>> report = depthloop.export_checkpoint(f"{tmp.name}/unet.pt", f"{tmp.name}/unet.onnx")
        >>> tmp.cleanup()
        >>> report.frames, report.method, report.summary
        (1, 'disparity_unet', 'exported disparity_unet at 32x16 to .../unet.onnx (...)')
    """
    # imported here: onnx takes about a second to import, and fill / predict never need it
    from depthloop.network.export import export_onnx, load_exportable

    checkpoint, output = Path(checkpoint), Path(output)
    for flag, value in (("--width", width), ("--height", height)):
        if value is not None:
            checked(flag, positive_integer, value)
    if output.resolve() == checkpoint.resolve():
        raise file_error(output, "is the checkpoint itself; write somewhere else")
    if output.is_dir():
        raise file_error(output, "is a folder; give the path of the .onnx file to write")
    check_output(output, [checkpoint], overwrite=overwrite, folder=False, suffix=".onnx")
    loaded = load_exportable(checkpoint)
    width = loaded.input_size[0] if width is None else width
    height = loaded.input_size[1] if height is None else height
    difference = export_onnx(loaded, output, width, height, replace=overwrite)
    summary = (
        f"exported {loaded.kind} at {width}x{height} to {output} "
        f"(onnxruntime vs torch max difference {difference:.2g})"
    )
    return Report(1, loaded.kind, output, summary)
