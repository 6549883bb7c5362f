"""Adapting the guided filler to a tree of the user's own frames, with no ground truth.

The filler (a shipped checkpoint, or a fresh network) learns the tree's own measured pixels,
hidden in the kinds and shares of the tree's own holes (``hidden_measurements`` with the
``kinds`` hiding of ``depthloop.data.guided_dataset``), and, where the tree has right views,
the photometric term on its true holes. It trains through the one training loop
(``depthloop.training.trainer.train_model``) on random crops of the frames, each encoded on the
whole frame first, so any frame size batches; validation hides fixed pixels of up to
``VAL_FRAMES`` frames. Where the tree has right views, each frame's left band is matched again
from them first (``depthloop.fill.stereo.remeasure_band``), as the guided fill does at work,
so the network learns the holes it will be given. After every epoch the model so far (the
epoch of lowest validation loss) is written atomically: an interrupted run leaves the last good
checkpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import torch

from depthloop.data.guided_dataset import HIDDEN_MEASUREMENTS, KIND_HIDING, GuidedDataset
from depthloop.fill.stereo import remeasure_band
from depthloop.io.cityscapes import Frame, frame_path, read_disparity
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint, save_checkpoint
from depthloop.network.guided_encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.network.unet import UNet
from depthloop.training.fit import final_scores
from depthloop.training.guided_loss import GuidedObjective, guided_train_config
from depthloop.training.trainer import train_model

# a fresh filler is the network of params.yaml's guided section (base 8, depth 4, separable;
# tests/unit/pipeline/test_adapt.py holds these constants to it)
FRESH_MODEL_ARGS = {
    "in_channels": GUIDED_CHANNELS,
    "out_channels": GUIDED_OUTPUTS,
    "base_width": 8,
    "depth": 4,
    "separable": True,
}
FRESH_RESIDUAL_FRACTION = 0.25  # guided.residual_fraction: the residual's share of the spread
# crops the network trains on, (width, height) px: the guided filler's training size (the
# prepared 240x160, rounded to 2**depth); a 741x500 real frame holds ~9 different ones
CROP = (256, 160)
VAL_FRAMES = 8  # validation: the first frames (fixed hiding), enough to pick an epoch
# crops cut from each hidden frame: its encoding costs ~0.3 s at 741x500 (~2 s at 2048x1024),
# more than the network's step on one crop; a batch of 8 crops holds 2 hidings
CROPS_PER_FRAME = 4
PHOTOMETRIC_WEIGHT = 1.0  # guided.photometric_weight: the warped right view on the true holes


@dataclass(frozen=True)
class AdaptConfig:
    """The knobs of one adaptation run (the command's options, or the adapt stage's params)."""

    # passes of at least ``steps_per_epoch`` steps: 50 steps adapt a 2-frame 741x500 tree in
    # 56 s on 2 quiet cores (3.4 min on busy ones), 100 frames at 480x240 (100 steps) in 83 s
    epochs: int = 2
    steps_per_epoch: int = 25  # at least this many steps per epoch, on any number of frames
    batch_size: int = 8
    lr: float = 0.003  # guided.lr: the filler's own one-cycle peak, fine-tuning or fresh
    seed: int = 0
    device: str = "auto"
    num_workers: int = 0  # loader processes (hiding costs ~0.3 s per 741x500 frame)


def crop_size(tree: Path, frame: Frame, step: int) -> tuple[int, int]:
    """CROP, or the size of ``frame`` where that is smaller, in multiples of ``step`` (the
    U-Net halves a crop evenly at every level; a smaller frame is padded to it)."""
    height, width = read_disparity(frame_path(tree, "disparity", frame)).shape
    rounded_up = lambda side, limit: -(-min(side, limit) // step) * step  # noqa: E731
    return rounded_up(width, CROP[0]), rounded_up(height, CROP[1])


def adapted_datasets(
    tree: Path, frames: list[Frame], config: AdaptConfig, right_views: bool, crop: tuple[int, int]
) -> tuple[GuidedDataset, GuidedDataset]:
    """(train, val) crops of ``frames`` of ``tree``: every epoch at least
    ``steps_per_epoch`` batches of fresh hidings and crops; val the first VAL_FRAMES frames,
    hidden and cropped the same way every epoch."""
    per_step = max(1, config.batch_size // CROPS_PER_FRAME)  # hidden frames in a batch
    repeats = max(1, math.ceil(config.steps_per_epoch * per_step / len(frames)))

    def dataset(subset: list[Frame], fixed: bool, times: int) -> GuidedDataset:
        return GuidedDataset(
            subset,
            tree,
            measured_root=tree,
            supervision=HIDDEN_MEASUREMENTS,
            hiding=KIND_HIDING,
            crop=crop,
            right_views=right_views,
            seed=config.seed,
            fixed_hiding=fixed,
            repeats=times,
            crops_per_item=CROPS_PER_FRAME,
            remeasure=remeasure_band if right_views else None,
        )

    train, val = dataset(frames, False, repeats), dataset(frames[:VAL_FRAMES], True, 1)
    return train, val


def adapt_filler(
    tree: Path,
    frames: list[Frame],
    model_path: Path,
    *,
    from_checkpoint: Path | None,
    config: AdaptConfig,
    right_views: bool,
    params: dict | None = None,
    log_path: Path | None = None,
    description: str = "adapt",
) -> list[dict]:
    """Fit the guided filler (from ``from_checkpoint``'s weights, or fresh) on ``frames`` of
    ``tree`` and save it as a ``guided_filler`` checkpoint at ``model_path`` after every
    epoch; return the per-epoch log. The frames' ground truth is never read."""
    torch.manual_seed(config.seed)
    if from_checkpoint is not None:
        loaded = load_checkpoint(from_checkpoint, GUIDED_KIND)
        model, model_args = loaded.model, dict(loaded.model_args)
        residual_fraction = float(loaded.extra["residual_fraction"])
        input_size = loaded.input_size
    else:
        model_args = dict(FRESH_MODEL_ARGS)
        model, residual_fraction = UNet(**model_args), FRESH_RESIDUAL_FRACTION
        input_size = CROP
    crop = crop_size(tree, frames[0], 2 ** model_args["depth"])
    train_set, val_set = adapted_datasets(tree, frames, config, right_views, crop)
    per_step = max(1, config.batch_size // CROPS_PER_FRAME)
    weight = PHOTOMETRIC_WEIGHT if right_views else 0.0
    extra = {
        "supervision": HIDDEN_MEASUREMENTS,
        "hiding": KIND_HIDING,
        "photometric_weight": weight,
        "residual_fraction": residual_fraction,
        "adapted_frames": len(frames),
        "adapted_from": "" if from_checkpoint is None else from_checkpoint.name,
    }
    recorded = {"adapt": vars(config) | {"crop": list(crop)}} | (params or {})

    def save(weights: dict[str, torch.Tensor], log: list[dict]) -> None:
        snapshot = UNet(**model_args)
        snapshot.load_state_dict(weights)
        save_checkpoint(
            model_path,
            snapshot,
            kind=GUIDED_KIND,
            model_args=model_args,
            target_scale=1.0,
            input_size=(int(input_size[0]), int(input_size[1])),
            params=recorded,
            extra=extra | final_scores(log, keep_best=True),
        )

    # a step's batch: hidden frames of CROPS_PER_FRAME crops each
    train_config = guided_train_config(
        config.epochs, per_step, config.lr, config.seed, config.num_workers, config.device
    )
    return train_model(
        model,
        train_set,
        val_set,
        train_config,
        model_args=model_args,
        objective=GuidedObjective(residual_fraction, photometric_weight=weight),
        keep_best=True,
        log_path=log_path,
        description=description,
        on_epoch=save,
    )
