"""The paper's networks on maps a few pixels high or wide: refused with the way out, not
filled far off every measurement; a map the network can see is filled."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from depthloop.command.fill import fill_tree
from depthloop.command.fillers import load_filler
from depthloop.errors import DepthloopError
from depthloop.io.cityscapes import encode_disparity, write_png
from depthloop.network.checkpoint import COMPLETION_KIND
from depthloop.network.unet import UNet
from tests.helpers import save_tiny_checkpoint, tiny_loop_checkpoint

INPUT = (32, 16)  # the tiny networks' input size; depth 2: no side under 32/4 x 16/4 px


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("size")
    torch.manual_seed(0)
    args: dict[str, Any] = {"in_channels": 2, "out_channels": 1, "base_width": 4, "depth": 2}
    args["separable"] = False
    completion = save_tiny_checkpoint(
        folder / "completion.pt", UNet(**args), COMPLETION_KIND, args, INPUT, 32.0
    )
    return {"completion": completion, "loop": tiny_loop_checkpoint(folder / "loop.pt")}


def frame(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    values = np.full((height, width), 16.95, np.float32)
    valid = np.ones((height, width), bool)
    valid.ravel()[1::2] = False  # every other pixel a hole
    rgb = np.full((height, width, 3), 128, np.uint8)
    return encode_disparity(values, valid), rgb


@pytest.mark.parametrize("name", ["completion", "loop"])
@pytest.mark.parametrize("shape", [(1, 40), (3, 40), (40, 1), (40, 3), (2, 2)])
def test_a_map_too_small_for_the_network_is_refused(checkpoints, name, shape):
    codes, rgb = frame(*shape)
    filler = load_filler(checkpoints[name])
    with pytest.raises(DepthloopError, match="cannot fill a map under 8x4 px.*--method background"):
        filler.fill(codes, rgb)


def test_the_command_names_the_file(checkpoints, tmp_path):
    codes, _ = frame(3, 40)
    path = tmp_path / "thin.png"
    write_png(path, codes)
    with pytest.raises(DepthloopError, match=f"^{path}: the frame is 40x3 px"):
        fill_tree(path, tmp_path / "out.png", model=checkpoints["completion"])
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("name", ["completion", "loop"])
def test_a_map_the_network_can_see_is_filled(checkpoints, name):
    codes, rgb = frame(4, 8)
    filled = load_filler(checkpoints[name]).fill(codes, rgb).disparity
    np.testing.assert_array_equal(filled[codes > 0], codes[codes > 0])
