"""Checkpoints the command must not trust: stored values out of range (input size, depth, width,
target scale), weights that hold NaN and a file that is not weights-only are refused before a
model is built, with one line that names the file (and, for a pickle, that it is not to be
trusted), the user's folder unchanged.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from depthloop.network.checkpoint import COMPLETION_KIND
from tests.helpers import (
    MODEL_ARGS,
    forkserver,
    model,
    refuse_case,
    tree,
)

FORKSERVER = forkserver(["depthloop.cli", "tests.helpers"])


def crafted(work: Path, **changes) -> Path:
    """A copy of the completion checkpoint with stored values replaced."""
    raw = torch.load(model(work), weights_only=True)
    for key, value in changes.items():
        if key == "nan_weights":
            raw["state_dict"] = {
                name: t.fill_(float("nan")) if t.is_floating_point() else t
                for name, t in raw["state_dict"].items()
            }
        elif key in MODEL_ARGS:
            raw["model_args"] = raw["model_args"] | {key: value}
        else:
            raw[key] = value
    path = work / "crafted.pt"
    torch.save(raw, path)
    return path


CRAFTED = {
    "input_size_zero": ({"input_size": (0, 0)}, "input_size is (0, 0), expected"),
    "input_size_text": ({"input_size": ("a", "b")}, "input_size is ('a', 'b'), expected"),
    "depth_40": ({"depth": 40}, "model_args.depth is 40, expected an int in 1..8"),
    "huge_width": ({"base_width": 256, "depth": 8}, "channels at the deepest level"),
    "nan_weights": ({"nan_weights": True}, "hold NaN or inf: training diverged"),
    "target_scale_zero": ({"target_scale": 0.0}, "target_scale is 0.0, expected a finite"),
    "target_scale_inf": ({"target_scale": float("inf")}, "target_scale is inf, expected"),
}


@pytest.mark.parametrize("case", CRAFTED)
def test_crafted_checkpoint_is_refused_before_building(work, tmp_path, case):
    changes, problem = CRAFTED[case]
    path = crafted(work, **changes)
    argv = ["fill", tree(work), work / "out", "--model", path]
    refuse_case(work, tmp_path, argv, path, problem)


def test_checkpoint_error_says_the_file_is_not_to_be_trusted(work, tmp_path):
    path = work / "pickled.pt"
    torch.save({"kind": COMPLETION_KIND, "params": Path("x")}, path)  # not weights-only
    argv = ["fill", tree(work), work / "out", "--model", path]
    result = refuse_case(work, tmp_path, argv, path, "not a depthloop checkpoint")
    assert "must not be trusted" in result.last_line
    assert "weights_only=False" not in result.output
