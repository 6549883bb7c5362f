"""``depthloop predict`` as one call: disparity from the left RGB image with a loop network."""

from __future__ import annotations

from pathlib import Path

from depthloop.command.cluster import (
    WorkerTask,
    predict_function,
)
from depthloop.command.frame_jobs import (
    Job,
)
from depthloop.command.inputs import (
    Report,
    check_input,
    check_shared_arguments,
    input_jobs,
    refuse_tree_options,
    write_frames,
)
from depthloop.io.guards import check_output


def predict_tree(
    input: str | Path,
    output: str | Path,
    loop_model: str | Path,
    *,
    splits: list[str] | None = None,
    shard: str | None = None,
    cluster: str | None = None,
    overwrite: bool = False,
    device: str = "auto",
) -> Report:
    """Predict disparity from left RGB images with a loop checkpoint, as ``depthloop predict``.

    The network runs on one PNG or on the left image of every frame of a Cityscapes tree; each
    prediction is written at its image's own resolution, with the command's guards and
    atomic output.

    Args:
        input: an 8-bit RGB PNG, or a Cityscapes root (``leftImg8bit/``).
        output: the PNG to write for one image (``.png``), or a root receiving a tree's
            predictions as ``disparity/SPLIT/CITY/STEM_disparity.png``; each map is uint16
            Cityscapes codes (H, W) of its image's size, ``d = (p - 1) / 256`` px.
        loop_model: a loop checkpoint (``models/unet_K.pt``, the paper's disparity U-Net).
        splits: the tree's splits to predict (default: every folder in ``leftImg8bit/``).
        shard: ``"I/N"``: only shard I of N of the tree (frames I, I+N, ... in sorted order).
        cluster: the address of a Dask scheduler to run the tree on (``tcp://host:8786``).
        overwrite: replace an existing ``output`` that depthloop wrote.
        device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``.

    Returns:
        The ``Report``: ``frames`` predicted, ``method`` ``"loop"``, ``output``, and its
        ``summary`` line.

    Raises:
        DepthloopError: a bad option, an input that is neither a PNG nor a tree, an output
            that exists (without ``overwrite``) or has the wrong suffix, ``shard`` or
            ``cluster`` for one file, a missing or wrong-kind checkpoint, or an unreadable
            image; the message names the file and the fix.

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
        >>> left = f"{tmp.name}/frame_leftImg8bit.png"
        >>> depthloop.write_png(left, np.zeros((24, 40, 3), np.uint8))
        >>> report = depthloop.predict_tree(left, f"{tmp.name}/pred.png", f"{tmp.name}/unet.pt",
        ...                                 device="cpu")
        >>> predicted = depthloop.read_disparity(f"{tmp.name}/pred.png")
        >>> tmp.cleanup()
        >>> report.frames, report.method, predicted.dtype, predicted.shape  # the image's size
        (1, 'loop', dtype('uint16'), (24, 40))
    """
    input, output, loop_model = Path(input), Path(output), Path(loop_model)
    check_shared_arguments(splits, shard, device, overwrite)
    check_input(input, "an RGB PNG", layouts=False)
    inputs = [input, loop_model]
    folder = input.is_dir()
    if folder:
        check_output(output, inputs, overwrite=overwrite, folder=True)
        jobs = input_jobs(input, splits, shard, disparity=False, rgb=True)
    else:
        refuse_tree_options(input, shard, cluster)
        check_output(output, inputs, overwrite=overwrite, folder=False, suffix=".png")
        jobs = [Job(None, input, Path())]
    task = WorkerTask(predict_function, (loop_model, device))
    write_frames(jobs, output, task, task.function(), "predict", folder, overwrite, cluster)
    summary = f"predicted {len(jobs)} frame(s) into {output}"
    return Report(len(jobs), "loop", output, summary)
