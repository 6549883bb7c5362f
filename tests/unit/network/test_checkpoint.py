"""Round-trip, atomic-write and error tests for U-Net checkpoints."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import pytest
import torch

from depthloop.errors import DepthloopError
from depthloop.network import checkpoint as checkpoint_module
from depthloop.network.checkpoint import build_model, load_checkpoint, save_checkpoint
from depthloop.network.unet import UNet
from tests.helpers import output_bias

torch.set_num_threads(1)

MODEL_ARGS = {"in_channels": 2, "out_channels": 1, "base_width": 4, "depth": 2, "separable": True}
PARAMS = {"train_completion": {"epochs": 3, "lr": 1e-3, "use_rgb": False, "size": [48, 32]}}


@pytest.fixture
def trained_model() -> UNet:
    """A UNet whose weights and BatchNorm stats differ from a fresh build."""
    torch.manual_seed(0)
    model = build_model(MODEL_ARGS).train()
    model(torch.randn(4, 2, 16, 24))  # updates BatchNorm running stats
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.add_(torch.randn_like(parameter) * 0.1)
    return model.eval()


def save(path: Path, model: Any, **overrides) -> None:
    values: dict[str, Any] = {
        "kind": "completion_unet",
        "model_args": MODEL_ARGS,
        "target_scale": 64.0,
        "input_size": (48, 32),
        "params": PARAMS,
        "extra": {"epoch": 3, "val_loss": 0.25},
    } | overrides
    save_checkpoint(path, model, **values)


def test_round_trip_gives_identical_outputs(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "completion.pt"
    save(path, trained_model)
    loaded = load_checkpoint(path, expected_kind="completion_unet")
    batch = torch.randn(1, 2, 23, 37)
    with torch.no_grad():
        assert torch.equal(loaded.model(batch), trained_model(batch))
    assert not loaded.model.training
    assert loaded.kind == "completion_unet"
    assert loaded.model_args == MODEL_ARGS
    assert loaded.target_scale == 64.0
    assert loaded.input_size == (48, 32)
    assert loaded.params == PARAMS
    assert loaded.extra == {"epoch": 3, "val_loss": 0.25}
    with pytest.raises(dataclasses.FrozenInstanceError):
        loaded.kind = "other"  # type: ignore[misc]


def test_extra_defaults_to_empty_dict(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model, extra=None)
    assert load_checkpoint(path, "completion_unet").extra == {}


def test_file_is_loadable_weights_only(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model)
    raw = torch.load(path, weights_only=True)
    assert set(checkpoint_module.REQUIRED_KEYS) <= set(raw)
    assert isinstance(build_model(raw["model_args"]), UNet)


def test_missing_file_names_it_and_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "absent.pt"
    with pytest.raises(DepthloopError, match=r"absent\.pt: checkpoint missing; check the path"):
        load_checkpoint(path, "disparity_unet")


def test_junk_bytes_are_not_loadable(tmp_path: Path) -> None:
    path = tmp_path / "junk.pt"
    path.write_bytes(b"this is not a checkpoint \x00\x01\x02")
    with pytest.raises(DepthloopError, match=r"junk\.pt: not a loadable weights-only checkpoint"):
        load_checkpoint(path, "disparity_unet")


def test_truncated_file_is_not_loadable(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "cut.pt"
    save(path, trained_model)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DepthloopError, match=r"cut\.pt: not a loadable weights-only checkpoint"):
        load_checkpoint(path, "completion_unet")


def test_non_weights_only_pickle_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pickled.pt"
    torch.save({"kind": "disparity_unet", "params": Path("x")}, path)
    with pytest.raises(DepthloopError, match=r"pickled\.pt: not a loadable weights-only"):
        load_checkpoint(path, "disparity_unet")


def test_non_dict_checkpoint_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), path)
    with pytest.raises(DepthloopError, match=r"tensor\.pt: .*holds a Tensor"):
        load_checkpoint(path, "disparity_unet")


def test_wrong_kind_says_both_kinds(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model, kind="disparity_unet")
    with pytest.raises(
        DepthloopError,
        match=r"model\.pt: is a 'disparity_unet' checkpoint, expected 'completion_unet'",
    ):
        load_checkpoint(path, "completion_unet")


def test_missing_keys_are_listed(tmp_path: Path) -> None:
    path = tmp_path / "partial.pt"
    torch.save({"kind": "completion_unet", "model_args": MODEL_ARGS}, path)
    with pytest.raises(DepthloopError, match=r"partial\.pt: checkpoint lacks keys") as error:
        load_checkpoint(path, "completion_unet")
    for key in ("target_scale", "input_size", "params", "state_dict"):
        assert key in str(error.value)
    assert "'kind'" not in str(error.value)


def test_weights_that_do_not_match_model_args_are_refused(
    tmp_path: Path, trained_model: UNet
) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model)
    raw = torch.load(path, weights_only=True)
    raw["model_args"] = MODEL_ARGS | {"base_width": 8}
    torch.save(raw, path)
    with pytest.raises(DepthloopError, match=r"model\.pt: weights do not match model_args"):
        load_checkpoint(path, "completion_unet")


def test_save_leaves_only_the_checkpoint(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "sub" / "model.pt"
    save(path, trained_model)
    save(path, trained_model, target_scale=32.0)  # overwriting works too
    assert [p.name for p in path.parent.iterdir()] == ["model.pt"]
    assert load_checkpoint(path, "completion_unet").target_scale == 32.0


def test_same_model_saves_the_same_bytes(tmp_path: Path, trained_model: UNet) -> None:
    save(tmp_path / "a.pt", trained_model)
    save(tmp_path / "b.pt", trained_model)
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "b.pt").read_bytes()


def test_failed_save_keeps_the_existing_file(
    tmp_path: Path, trained_model: UNet, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model)
    before = path.read_bytes()

    def failing_save(obj: object, file) -> None:
        file.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint_module.torch, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        save(path, trained_model, target_scale=1.0)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


def test_unstorable_params_are_refused_before_writing(tmp_path: Path, trained_model: UNet) -> None:
    path = tmp_path / "model.pt"
    with pytest.raises(ValueError, match=r"params\['data'\] is a PosixPath.*str\(path\)"):
        save(path, trained_model, params={"data": Path("data/raw")})
    assert list(tmp_path.iterdir()) == []


def test_model_args_must_describe_the_model(tmp_path: Path, trained_model: UNet) -> None:
    with pytest.raises(ValueError, match="do not describe the model"):
        save(tmp_path / "model.pt", trained_model, model_args=MODEL_ARGS | {"separable": False})


@pytest.mark.parametrize("target_scale", [0.0, -1.0, float("nan"), float("inf")])
def test_target_scale_must_be_positive_and_finite(
    tmp_path: Path, trained_model: UNet, target_scale: float
) -> None:
    with pytest.raises(ValueError, match="target_scale"):
        save(tmp_path / "model.pt", trained_model, target_scale=target_scale)


def test_non_finite_weights_are_refused_before_writing(tmp_path: Path, trained_model: UNet) -> None:
    with torch.no_grad():
        output_bias(trained_model).fill_(float("nan"))
    with pytest.raises(ValueError, match=r"weights \['outc.bias'\] hold NaN or inf; not saved"):
        save(tmp_path / "model.pt", trained_model)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"depth": 40}, "model_args.depth is 40, expected an int in 1..8"),
        ({"depth": True}, "model_args.depth is True"),
        ({"width": 3}, "are not the UNet's"),
    ],
)
def test_model_args_out_of_bounds_are_refused_without_building(
    tmp_path: Path, trained_model: UNet, monkeypatch: pytest.MonkeyPatch, change, problem
) -> None:
    path = tmp_path / "model.pt"
    save(path, trained_model)
    raw = torch.load(path, weights_only=True)
    raw["model_args"] = MODEL_ARGS | change
    torch.save(raw, path)
    monkeypatch.setattr(checkpoint_module, "build_model", lambda args: pytest.fail("built"))
    with pytest.raises(DepthloopError, match=re.escape(problem) + ".*must not be trusted"):
        load_checkpoint(path, "completion_unet")
