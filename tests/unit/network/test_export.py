"""ONNX export: onnxruntime equals torch, metadata travels with the file, failures write nothing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import onnx
import pytest
import torch

from depthloop.cli import main
from depthloop.network import export as export_module
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    LOOP_KIND,
    load_checkpoint,
    save_checkpoint,
)
from depthloop.network.export import export_onnx, ort_session, read_metadata, run_onnx
from depthloop.network.unet import UNet
from tests.helpers import save_tiny_checkpoint

MODEL_SIZE = (32, 16)  # (width, height)
TARGET_SCALE = 32.0


def tiny_checkpoint(path: Path, kind: str, in_channels: int, separable: bool) -> Path:
    """A tiny U-Net with non-trivial BatchNorm statistics, so eval differs from train mode."""
    torch.manual_seed(1)
    args: dict[str, Any] = {"in_channels": in_channels, "out_channels": 1, "base_width": 4}
    args |= {"depth": 2, "separable": separable}
    model = UNet(**args).train()
    with torch.no_grad():
        model(torch.rand(4, in_channels, 16, 32) * 3.0)  # moves the running stats
    return save_tiny_checkpoint(path, model.eval(), kind, args, MODEL_SIZE, TARGET_SCALE)


@pytest.fixture
def completion(tmp_path) -> Path:
    return tiny_checkpoint(tmp_path / "completion.pt", COMPLETION_KIND, 2, separable=True)


@pytest.fixture
def loop(tmp_path) -> Path:
    return tiny_checkpoint(tmp_path / "unet.pt", LOOP_KIND, 3, separable=False)


def torch_disparity(model: torch.nn.Module, batch: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return model(torch.from_numpy(batch)).numpy()[:, 0] * np.float32(TARGET_SCALE)


@pytest.mark.parametrize("kind", ["completion", "loop"])
def test_onnxruntime_equals_torch(completion, loop, tmp_path, kind):
    path = {"completion": completion, "loop": loop}[kind]
    loaded = load_checkpoint(path, COMPLETION_KIND if kind == "completion" else LOOP_KIND)
    onnx_path = tmp_path / "model.onnx"
    width, height = 40, 24  # not the trained size, and not a multiple of 2**depth
    assert export_onnx(loaded, onnx_path, width, height) <= 1e-4
    channels = loaded.model_args["in_channels"]
    batch = np.random.default_rng(7).random((3, channels, height, width), dtype=np.float32)
    expected = torch_disparity(loaded.model, batch)
    actual = run_onnx(ort_session(onnx_path, threads=1), batch, loaded.target_scale)
    assert actual.shape == (3, height, width)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-4 * TARGET_SCALE)
    assert np.abs(expected).max() > 0.1  # the comparison is not between two zero maps


def test_metadata_describes_the_export(completion, tmp_path):
    onnx_path = tmp_path / "completion.onnx"
    assert main(["export-onnx", str(completion), str(onnx_path), "--width", "48"]) is None
    meta = read_metadata(onnx_path)
    assert meta["kind"] == COMPLETION_KIND
    assert float(meta["target_scale"]) == TARGET_SCALE
    assert (meta["input_width"], meta["input_height"]) == ("48", "16")  # height: the trained one
    assert (meta["trained_width"], meta["trained_height"]) == ("32", "16")
    assert meta["in_channels"] == "2" and meta["use_rgb"] == "false"
    session = ort_session(onnx_path)
    assert session.get_inputs()[0].shape[1:] == [2, 16, 48]


def test_failed_check_writes_nothing(completion, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(export_module, "CHECK_ATOL", -1.0)  # no difference can pass
    onnx_path = tmp_path / "completion.onnx"
    with pytest.raises(SystemExit) as exit_:
        main(["export-onnx", str(completion), str(onnx_path)])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith(f"depthloop: error: {onnx_path}: not written")
    assert list(tmp_path.glob("*.onnx")) == []


@pytest.mark.parametrize("problem", ["missing", "wrong kind"])
def test_bad_checkpoint_exits_2(tmp_path, capsys, problem):
    path = tmp_path / "model.pt"
    if problem == "wrong kind":
        model = UNet(2, base_width=4, depth=2)
        args = {"in_channels": 2, "base_width": 4, "depth": 2}
        kept = {"target_scale": 1.0, "input_size": (8, 8), "params": {}}
        save_checkpoint(path, model, kind="other", model_args=args, **kept)
    with pytest.raises(SystemExit) as exit_:
        main(["export-onnx", str(path), str(tmp_path / "out.onnx")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert err.startswith(f"depthloop: error: {path}: ")
    expected = "checkpoint missing" if problem == "missing" else "not a 'completion_unet' or"
    assert expected in err
    assert not (tmp_path / "out.onnx").exists()


def test_no_slice_where_nothing_is_padded(completion, tmp_path):
    """A size that is a multiple of 2**depth is not padded, so the graph holds no crop back to
    the input's size (two Slice nodes and their shape arithmetic cost the guided filler about
    1 ms of its network's 15 at 480x320); padded sizes are cropped
    (``test_onnxruntime_equals_torch`` exports at 40x24)."""
    loaded = load_checkpoint(completion, COMPLETION_KIND)
    onnx_path = tmp_path / "model.onnx"
    export_onnx(loaded, onnx_path, *MODEL_SIZE)
    assert "Slice" not in [node.op_type for node in onnx.load(str(onnx_path)).graph.node]
