"""The training loop: both losses learn, the log is written, resume is exact."""

from __future__ import annotations

import pytest
import torch

from depthloop.errors import DepthloopError
from depthloop.network.checkpoint import LOOP_KIND as KIND
from depthloop.network.checkpoint import load_checkpoint
from depthloop.pipeline.train import train_disparity_unet
from depthloop.training.trainer import TrainConfig, loss_fn, read_log


def config(epochs, loss="image", lr=0.01):
    return TrainConfig(
        epochs=epochs, batch_size=2, lr=lr, loss=loss, seed=0, target_scale=32.0, device="cpu"
    )


def interrupted(*args, **kwargs):
    raise KeyboardInterrupt  # the process dies before the model is written


@pytest.mark.parametrize(
    ("kind", "expected"),
    [("image", (1.0 + 0.0 + 4.0 + 1.0) / 4), ("masked", (1.0 + 4.0) / 2)],
)
def test_loss_table(kind, expected):
    predicted = torch.tensor([[[[1.0, 0.0], [2.0, 1.0]]]])
    target = torch.tensor([[[[0.0, 0.0], [0.0, 0.0]]]])
    valid = torch.tensor([[[[True, False], [True, False]]]])
    assert loss_fn(kind, predicted, target, valid).item() == pytest.approx(expected)


@pytest.mark.parametrize("loss", ["image", "masked"])
def test_training_reduces_the_loss_and_saves_a_loadable_model(prepared_tree, tmp_path, loss):
    prepared, gen0, _ = prepared_tree
    log = train_disparity_unet(
        prepared,
        gen0,
        tmp_path / "unet.pt",
        config=config(4, loss),
        base_width=4,
        depth=2,
        params={"loss": loss},
        log_path=tmp_path / "log.tsv",
    )
    assert len(log) == 4
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert [row["epoch"] for row in read_log(tmp_path / "log.tsv")] == [1, 2, 3, 4]
    loaded = load_checkpoint(tmp_path / "unet.pt", KIND)
    assert loaded.input_size == (32, 16) and loaded.params == {"loss": loss}


def test_resume_after_interruption_is_bit_identical(prepared_tree, tmp_path, monkeypatch):
    prepared, gen0, _ = prepared_tree
    common = {"base_width": 4, "depth": 2, "params": {}}
    train_disparity_unet(prepared, gen0, tmp_path / "straight.pt", config=config(3), **common)

    resume = tmp_path / "resume.pt"
    # an interrupted run: 2 epochs done, resume file left behind, no model written
    import depthloop.training.fit as train_module

    monkeypatch.setattr(train_module, "save_checkpoint", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_disparity_unet(
            prepared, gen0, tmp_path / "never.pt", config=config(2), resume_path=resume, **common
        )
    monkeypatch.undo()
    assert resume.exists()
    log = train_disparity_unet(
        prepared, gen0, tmp_path / "resumed.pt", config=config(3), resume_path=resume, **common
    )
    assert [row["epoch"] for row in log] == [1, 2, 3] and not resume.exists()
    straight = load_checkpoint(tmp_path / "straight.pt", KIND).model.state_dict()
    resumed = load_checkpoint(tmp_path / "resumed.pt", KIND).model.state_dict()
    assert all(torch.equal(straight[name], resumed[name]) for name in straight)


def test_resume_file_of_other_settings_is_ignored(prepared_tree, tmp_path, monkeypatch):
    prepared, gen0, _ = prepared_tree
    common = {"base_width": 4, "depth": 2, "params": {}}
    import depthloop.training.fit as train_module

    resume = tmp_path / "resume.pt"
    monkeypatch.setattr(train_module, "save_checkpoint", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_disparity_unet(
            prepared,
            gen0,
            tmp_path / "x.pt",
            config=config(1, lr=0.05),
            resume_path=resume,
            **common,
        )
    assert resume.exists()
    monkeypatch.undo()
    log = train_disparity_unet(
        prepared, gen0, tmp_path / "y.pt", config=config(1), resume_path=resume, **common
    )
    fresh = train_disparity_unet(prepared, gen0, tmp_path / "z.pt", config=config(1), **common)
    assert log[0]["train_loss"] == fresh[0]["train_loss"]  # started over, not from lr 0.05


def test_non_finite_loss_stops_training_before_anything_is_saved(prepared_tree, tmp_path):
    """A learning rate so large that the weights overflow: the loss turns inf or NaN."""
    prepared, gen0, _ = prepared_tree
    with pytest.raises(DepthloopError, match=r"params\.yaml: train diverged, the loss is"):
        train_disparity_unet(
            prepared,
            gen0,
            tmp_path / "unet.pt",
            config=config(3, lr=1e30),
            base_width=4,
            depth=2,
            params={},
            log_path=tmp_path / "log.tsv",
        )
    assert not (tmp_path / "unet.pt").exists()


@pytest.mark.parametrize("lr", [float("inf"), float("nan"), 0.0, -1e-3])
def test_learning_rate_must_be_finite_and_positive(prepared_tree, tmp_path, lr):
    prepared, gen0, _ = prepared_tree
    with pytest.raises(DepthloopError, match="learning rate of train must be a finite number"):
        train_disparity_unet(
            prepared,
            gen0,
            tmp_path / "u.pt",
            config=config(1, lr=lr),
            base_width=4,
            depth=2,
            params={},
        )
