"""``predict@k``: the loop model's disparity for every frame of every split (Cityscapes uint16)."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from stages.checkpoint import LoadedModel, load_checkpoint
from stages.cityscapes import Frame, encode_disparity, frame_path, read_frame_index, write_png
from stages.dataset import FrameDataset
from stages.errors import run_stage
from stages.outputs import atomic_dir
from stages.params import load_params
from stages.sharding import run_sharded
from stages.train import KIND
from stages.training import pick_device


def run_network(loaded: LoadedModel, batch: torch.Tensor, device: torch.device) -> np.ndarray:
    """Network output for a batch of inputs, in disparity pixels (N, H, W) float32."""
    model = loaded.model.to(device)
    x = batch.to(device)
    if device.type == "cpu":
        # channels_last runs the convolutions about 2x faster on CPU
        model = model.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)
    with (
        torch.inference_mode(),
        torch.autocast("cuda", torch.bfloat16, enabled=device.type == "cuda"),
    ):
        out = model(x).float()
    return (out[:, 0] * loaded.target_scale).cpu().numpy()


def predict_codes(
    loaded: LoadedModel,
    dataset: FrameDataset,
    batch_size: int,
    device: torch.device,
    description: str = "predict",
) -> Iterator[tuple[Frame, np.ndarray]]:
    """Yield (frame, uint16 prediction codes) for each frame; a value below 0 encodes as a hole."""
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False)
    for batch in tqdm(loader, desc=description):
        for index, disparity in zip(
            batch["index"].tolist(), run_network(loaded, batch["x"], device), strict=True
        ):
            yield dataset.frames[index], encode_disparity(disparity)


def _predict_shard(
    frames: list[Frame],
    model_path: Path,
    prepared: Path,
    out: Path,
    batch_size: int,
    device_name: str,
    description: str,
) -> int:
    loaded = load_checkpoint(model_path, KIND)
    dataset = FrameDataset(frames, prepared, model_input="rgb", target_scale=loaded.target_scale)
    device = pick_device(device_name)
    for frame, codes in predict_codes(loaded, dataset, batch_size, device, description):
        write_png(frame_path(out, "disparity", frame), codes)
    return len(frames)


def predict(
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
    load_checkpoint(model_path, KIND)  # fail before any output exists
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k", type=int, required=True)
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--prepared", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    params = load_params()
    section = params["predict"]
    predict(
        args.model,
        args.prepared,
        args.out,
        batch_size=section["batch_size"],
        workers=section["workers"],
        device=params["train"]["device"],
        description=f"predict@{args.k}",
    )


if __name__ == "__main__":
    run_stage("predict", main)
