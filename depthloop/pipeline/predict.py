"""``predict@k`` of the paper's loop: the loop model's disparity for every frame, uint16 codes."""

from __future__ import annotations

from pathlib import Path

from depthloop.data.dataset import FrameDataset
from depthloop.device import pick_device
from depthloop.fill.inference import predict_codes
from depthloop.io.atomic import atomic_dir
from depthloop.io.cityscapes import Frame, frame_path, read_frame_index, write_png
from depthloop.network.checkpoint import LOOP_KIND, load_checkpoint
from depthloop.pipeline.sharding import run_sharded


def _predict_shard(
    frames: list[Frame],
    model_path: Path,
    prepared: Path,
    out: Path,
    batch_size: int,
    device_name: str,
    description: str,
) -> int:
    loaded = load_checkpoint(model_path, LOOP_KIND)
    dataset = FrameDataset(frames, prepared, model_input="rgb", target_scale=loaded.target_scale)
    device = pick_device(device_name, "params.yaml: train.device")
    for frame, codes in predict_codes(loaded, dataset, batch_size, device, description):
        write_png(frame_path(out, "disparity", frame), codes)
    return len(frames)


def predict_generation(
    model_path: Path,
    prepared: Path,
    out: Path,
    *,
    batch_size: int,
    workers: int,
    device: str = "auto",
    description: str = "predict",
) -> int:
    """Write ``out/disparity/...`` for every indexed frame; return the frame count."""
    frames = read_frame_index(prepared / "frames.csv")
    load_checkpoint(model_path, LOOP_KIND)  # fail before any output exists
    with atomic_dir(out) as tmp:
        counts = run_sharded(
            _predict_shard,
            frames,
            workers,
            model_path,
            prepared,
            tmp,
            batch_size,
            device,
            description,
        )
    return sum(counts)
