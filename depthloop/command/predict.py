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
    """Predict disparity from the left RGB image of one PNG or of every frame of a Cityscapes
    tree with a loop checkpoint, written at each image's resolution, as ``depthloop predict``."""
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
