"""adapt_tree: the guided filler fitted to a tree's own frames, with the command's guards."""

from __future__ import annotations

import pytest
import torch

from depthloop.errors import DepthloopError
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from depthloop.network.guided_encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.params import load_params
from depthloop.pipeline.adapt import (
    CROP,
    FRESH_MODEL_ARGS,
    FRESH_RESIDUAL_FRACTION,
    PHOTOMETRIC_WEIGHT,
    crop_size,
)
from depthloop.pipeline.commands import adapt_tree, fill_tree
from tests.helpers import ROOT, run_cli, tiny_guided_checkpoint, write_tiny_tree

COUNTS = {"train": 2, "test": 1}


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "tree"
    write_tiny_tree(root, COUNTS, with_ground_truth=False)
    return root


def test_adapt_from_a_checkpoint_writes_a_guided_filler_that_fills(tmp_path, tree):
    start = tiny_guided_checkpoint(tmp_path / "start.pt")
    model = tmp_path / "adapted.pt"
    report = adapt_tree(tree, model, from_checkpoint=start, epochs=2, steps_per_epoch=1)
    assert report.frames == 3 and "3 frame(s)" in report.summary
    adapted, original = load_checkpoint(model, GUIDED_KIND), load_checkpoint(start, GUIDED_KIND)
    assert adapted.model_args == original.model_args
    assert adapted.extra["residual_fraction"] == original.extra["residual_fraction"]
    assert adapted.extra["hiding"] == "kinds" and adapted.extra["adapted_frames"] == 3
    assert adapted.extra["photometric_weight"] > 0  # the tree has right views
    moved = [
        not torch.equal(a, b)
        for a, b in zip(
            adapted.model.state_dict().values(), original.model.state_dict().values(), strict=True
        )
    ]
    assert any(moved)
    filled = fill_tree(tree, tmp_path / "filled", model=model)
    assert filled.frames == 3


def test_adapt_from_scratch_without_right_views(tmp_path):
    root = tmp_path / "tree"
    write_tiny_tree(root, {"test": 2}, with_right=False, with_ground_truth=False)
    model = tmp_path / "fresh.pt"
    assert run_cli(["adapt", root, model, "--epochs", "1", "--steps-per-epoch", "1"]) == 0
    loaded = load_checkpoint(model, GUIDED_KIND)
    assert loaded.extra["photometric_weight"] == 0.0 and loaded.extra["adapted_from"] == ""


def test_adapt_refuses_an_existing_model_without_overwrite(tmp_path, tree):
    model = tmp_path / "adapted.pt"
    adapt_tree(tree, model, epochs=1, steps_per_epoch=1)
    before = model.read_bytes()
    with pytest.raises(DepthloopError, match="exists; pass --overwrite"):
        adapt_tree(tree, model, epochs=1, steps_per_epoch=1)
    assert model.read_bytes() == before
    adapt_tree(tree, model, epochs=1, steps_per_epoch=1, seed=1, overwrite=True)
    assert model.read_bytes() != before


def test_adapt_does_not_overwrite_a_file_it_did_not_write(tmp_path, tree):
    other = tmp_path / "notes.pt"
    other.write_text("not a checkpoint")
    with pytest.raises(DepthloopError, match="not a guided filler depthloop wrote"):
        adapt_tree(tree, other, epochs=1, steps_per_epoch=1, overwrite=True)
    assert other.read_text() == "not a checkpoint"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ({"model": "model.png"}, "must be a .pt file"),
        ({"from_checkpoint": "missing.pt"}, "checkpoint missing"),
        ({"epochs": 0}, "--epochs 0: give a positive number"),
        ({"tree": "nowhere"}, "is not a folder"),
    ],
)
def test_adapt_refuses_bad_arguments_before_any_work(tmp_path, tree, args, message):
    call = {"tree": tree, "model": "adapted.pt"} | args
    call = {
        key: tmp_path / value if isinstance(value, str) else value for key, value in call.items()
    }
    tree_arg, model = call.pop("tree"), call.pop("model")
    with pytest.raises(DepthloopError, match=message):
        adapt_tree(tree_arg, model, **call)
    assert not (tmp_path / "adapted.pt").exists()


def test_crop_size_is_the_frame_where_smaller_in_multiples_of_the_step(tmp_path, tree):
    from depthloop.io.cityscapes import discover_frames

    frame = discover_frames(tree, ["train"], ("disparity",))[0]
    assert crop_size(tree, frame, 16) == (48, 32)  # the tiny 48x32 frames
    assert crop_size(tree, frame, 5) == (50, 35)
    assert all(side % 16 == 0 for side in CROP)


def test_a_fresh_filler_is_the_one_params_yaml_trains():
    """``depthloop adapt`` without --from (outside a project, no params.yaml to read) builds
    the guided filler of params.yaml's guided section: the constants cannot drift from it."""
    guided = load_params(ROOT / "params.yaml").guided
    assert FRESH_MODEL_ARGS == {
        "in_channels": GUIDED_CHANNELS,
        "out_channels": GUIDED_OUTPUTS,
        "base_width": guided.base_width,
        "depth": guided.depth,
        "separable": guided.separable,
    }
    assert FRESH_RESIDUAL_FRACTION == guided.residual_fraction
    assert PHOTOMETRIC_WEIGHT == guided.photometric_weight
