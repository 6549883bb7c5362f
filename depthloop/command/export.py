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
    """Export a checkpoint to ONNX at ``width`` x ``height`` (default: its input size), checked
    against torch before it is written, as ``depthloop export-onnx``."""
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
