"""``fill_guided``: the guided generation, every frame filled by a guided filler, with its
confidence (uint16 PNGs in the same layout: 65535 = 1 = measured)."""

from __future__ import annotations

from pathlib import Path

import torch
from tqdm import tqdm

from depthloop.fill.filler import encode_confidence, network_filler
from depthloop.io.cityscapes import (
    frame_path,
    read_disparity,
    read_frame_index,
    read_rgb,
    write_png,
)
from depthloop.io.outputs import atomic_dirs
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from depthloop.stereo.holes import RIGHT_VIEWS, has_right_views


def fill_guided_generation(
    model_path: Path, gen0: Path, prepared: Path, out: Path, confidence_out: Path
) -> int:
    """The guided generation: every frame of generation 0 filled by the guided filler, with
    its confidence (uint16 PNGs in the same layout), its left-border band matched again where
    ``prepared`` has the right views; return the frame count."""
    filler = network_filler(load_checkpoint(model_path, GUIDED_KIND), torch.device("cpu"))
    frames = read_frame_index(prepared / "frames.csv")
    views = ("leftImg8bit", RIGHT_VIEWS) if has_right_views(prepared) else ("leftImg8bit",)
    with atomic_dirs([out, confidence_out]) as (tmp, confidence_tmp):  # both or neither
        for frame in tqdm(frames, desc="fill_guided"):
            measured = read_disparity(frame_path(gen0, "disparity", frame))
            images = [read_rgb(frame_path(prepared, view, frame)) for view in views]
            filled = filler.fill(measured, *images)
            # a guided filler gives a confidence with every fill (gives_confidence)
            assert filled.confidence is not None, f"{model_path}: a fill without its confidence"
            write_png(frame_path(tmp, "disparity", frame), filled.disparity)
            write_png(
                frame_path(confidence_tmp, "disparity", frame),
                encode_confidence(filled.confidence),
            )
    return len(frames)
