"""``fill_guided``: the guided generation, every frame filled by a guided filler, with its
confidence (uint16 PNGs in the same layout: 65535 = 1 = measured), calibrated by the classical
fills' table where one is given (``depthloop.fill.gated``), at the tree's level
(``depthloop.fill.level``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from depthloop.fill.confidence import load_confidence_table
from depthloop.fill.filler import encode_confidence, network_filler
from depthloop.fill.gated import GATE_DEFAULT
from depthloop.fill.level import sampled, tree_level
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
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
    frames = read_frame_index(prepared / "frames.csv")
    right = has_right_views(prepared)
    views = ("leftImg8bit", RIGHT_VIEWS) if right else ("leftImg8bit",)

    def read(frame: Frame) -> tuple[np.ndarray, list[np.ndarray]]:
        measured = read_disparity(frame_path(gen0, "disparity", frame))
        return measured, [read_rgb(frame_path(prepared, view, frame)) for view in views]

    table = None if confidence_table is None else load_confidence_table(confidence_table)
    if table is not None:
        # the table at this tree's level (depthloop.fill.level), as depthloop fill states it
        sample = [read(frames[index]) for index in sampled(len(frames))]
        inputs = [(*decode_disparity(m), v[0], v[1] if right else None) for m, v in sample]
        level = tree_level(table, GATE_DEFAULT[right], inputs)
        table = table if level is None else table.at_level(level.level)
    filler = network_filler(
        load_checkpoint(model_path, GUIDED_KIND), torch.device("cpu"), table=table
    )
    with atomic_dirs([out, confidence_out]) as (tmp, confidence_tmp):  # both or neither
        for frame in tqdm(frames, desc="fill_guided"):
            measured, images = read(frame)
            filled = filler.fill(measured, *images)
            # a guided filler gives a confidence with every fill (gives_confidence)
            assert filled.confidence is not None, f"{model_path}: a fill without its confidence"
            write_png(frame_path(tmp, "disparity", frame), filled.disparity)
            write_png(
                frame_path(confidence_tmp, "disparity", frame),
                encode_confidence(filled.confidence),
            )
    return len(frames)
