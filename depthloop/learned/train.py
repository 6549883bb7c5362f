"""``train_guided@name``: the guided filler, trained with one supervision on the prepared tree.

``ground_truth`` learns the exact disparity of the hole pixels (embedded data only);
``hidden_measurements`` learns measured pixels hidden under hole-like shapes, plus the
photometric term on the true holes (any stereo tree, Cityscapes included). Early stopping keeps
the epoch with the lowest validation loss; the test split is never seen.
"""

from __future__ import annotations

from pathlib import Path

from depthloop.errors import file_error
from depthloop.learned.dataset import GROUND_TRUTH, GuidedDataset
from depthloop.learned.encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.learned.loss import GuidedObjective, guided_train_config
from depthloop.network.checkpoint import GUIDED_KIND
from depthloop.params import Params
from depthloop.training.fit import train_unet
from depthloop.training.trainer import TrainConfig


def guided_config(params: Params) -> TrainConfig:
    """The guided filler's TrainConfig (``guided_train_config``): its own section, the loop's
    workers and device."""
    section, train = params.guided, params.train
    return guided_train_config(
        section.epochs,
        section.batch_size,
        section.lr,
        section.seed,
        num_workers=train.num_workers,
        device=train.device,
    )


def train_guided_filler(
    prepared: Path,
    gen0: Path,
    model_path: Path,
    *,
    supervision: str,
    config: TrainConfig,
    base_width: int,
    depth: int,
    separable: bool,
    photometric_weight: float,
    residual_fraction: float,
    params: dict,
    log_path: Path | None = None,
    resume_path: Path | None = None,
    description: str = "train_guided",
    extra_trees: tuple[Path, ...] = (),
) -> list[dict]:
    """Train the guided filler with ``supervision`` and save it as a ``guided_filler``;
    ``extra_trees`` (the domain-randomised scenes) join the prepared tree's train and val."""
    if supervision == GROUND_TRUTH and not (prepared / "disparity_gt").is_dir():
        raise file_error(
            prepared / "disparity_gt",
            "missing: ground_truth supervision needs the embedded data's exact disparity; on a "
            "tree without it train hidden_measurements only (guided.supervisions in params.yaml)",
        )
    model_args = {
        "in_channels": GUIDED_CHANNELS,
        "out_channels": GUIDED_OUTPUTS,
        "base_width": base_width,
        "depth": depth,
        "separable": separable,
    }
    weight = 0.0 if supervision == GROUND_TRUTH else photometric_weight
    return train_unet(
        prepared,
        gen0,
        model_path,
        kind=GUIDED_KIND,
        model_args=model_args,
        dataset_args={"measured_root": gen0, "supervision": supervision, "seed": config.seed},
        val_dataset_args={"fixed_hiding": True},
        config=config,
        params=params,
        extra={
            "supervision": supervision,
            "photometric_weight": weight,
            "residual_fraction": residual_fraction,
        },
        log_path=log_path,
        resume_path=resume_path,
        description=description,
        dataset_class=GuidedDataset,
        objective=GuidedObjective(residual_fraction, photometric_weight=weight),
        keep_best=True,
        extra_trees=extra_trees,
    )
