"""``fill_guided``: the guided generation, every frame filled by a guided filler, with its
confidence (uint16 PNGs in the same layout: 65535 = 1 = measured), calibrated by the classical
fills' table where one is given (``depthloop.fill.gated``)."""

from __future__ import annotations

from pathlib import Path

import torch
from tqdm import tqdm

from depthloop.fill.confidence import load_confidence_table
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
    model_path: Path,
    gen0: Path,
    prepared: Path,
    out: Path,
    confidence_out: Path,
    confidence_table: Path | None = None,
) -> int:
    """The guided generation: every frame of generation 0 filled by the guided filler, with
    its confidence (uint16 PNGs in the same layout; calibrated by the table at
    ``confidence_table`` if given), its left-border band matched again where ``prepared`` has
    the right views; return the frame count."""
    table = None if confidence_table is None else load_confidence_table(confidence_table)
    filler = network_filler(
        load_checkpoint(model_path, GUIDED_KIND), torch.device("cpu"), table=table
    )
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
