"""Save and load U-Net checkpoints that rebuild their model from the stored constructor args."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from depthloop.errors import DepthloopError, file_error
from depthloop.io.outputs import atomic_file
from depthloop.network.unet import UNet

# What a checkpoint holds; load_checkpoint refuses a file of another kind.
LOOP_KIND = "disparity_unet"  # the loop's monocular U-Net: left RGB -> disparity
COMPLETION_KIND = "completion_unet"  # the paper's completion U-Net: map with holes -> filled map

REQUIRED_KEYS = ("kind", "model_args", "target_scale", "input_size", "params", "state_dict")
# Types torch.load(weights_only=True) reads back; anything else would make the file unloadable.
PLAIN_TYPES = (str, int, float, bool, type(None), torch.Tensor)


@dataclass(frozen=True)
class LoadedModel:
    """A checkpoint's model (eval mode) and the values stored with it."""

    model: UNet
    kind: str
    model_args: dict[str, Any]
    target_scale: float  # network output * target_scale = disparity in pixels
    input_size: tuple[int, int]  # (width, height) the network was trained at
    params: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)


def build_model(model_args: dict[str, Any]) -> UNet:
    """Build the UNet that ``model_args`` (its constructor kwargs) describe."""
    return UNet(**model_args)


def _check_plain(value: Any, where: str) -> None:
    """Raise ValueError unless ``value`` is nested dict/list/tuple of plain values or tensors."""
    if isinstance(value, PLAIN_TYPES):
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str | int):
                raise ValueError(f"{where} has a non-str/int key {key!r}")
            _check_plain(item, f"{where}[{key!r}]")
        return
    if isinstance(value, list | tuple):
        for index, item in enumerate(value):
            _check_plain(item, f"{where}[{index}]")
        return
    raise ValueError(
        f"{where} is a {type(value).__name__}; checkpoints store only dict/list/tuple/str/int/"
        "float/bool/None/tensors (convert it, e.g. str(path))"
    )


def _check_model_args(model: UNet, model_args: dict[str, Any]) -> None:
    """Raise ValueError unless ``model_args`` rebuild a model with ``model``'s weight shapes."""
    with torch.device("meta"):
        rebuilt = build_model(model_args)
    expected = {name: tuple(t.shape) for name, t in rebuilt.state_dict().items()}
    actual = {name: tuple(t.shape) for name, t in model.state_dict().items()}
    if expected != actual:
        raise ValueError(f"model_args {model_args} do not describe the model being saved")


def save_checkpoint(
    path: str | Path,
    model: UNet,
    *,
    kind: str,
    model_args: dict[str, Any],
    target_scale: float,
    input_size: tuple[int, int],
    params: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> None:
    """Write ``model`` and what rebuilds it to ``path`` atomically (``outputs.atomic_file``)."""
    path = Path(path)
    if not kind:
        raise ValueError("kind must be a non-empty string, e.g. 'disparity_unet'")
    if not (
        isinstance(target_scale, int | float) and math.isfinite(target_scale) and target_scale > 0
    ):
        raise ValueError(f"target_scale must be a finite number > 0, got {target_scale!r}")
    width, height = input_size
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise ValueError(f"input_size must be (width, height) positive ints, got {input_size!r}")
    _check_model_args(model, model_args)
    checkpoint = {
        "kind": kind,
        "model_args": dict(model_args),
        "target_scale": float(target_scale),
        "input_size": (width, height),
        "params": params,
        "extra": {} if extra is None else extra,
        "state_dict": {name: t.detach().cpu() for name, t in model.state_dict().items()},
    }
    for key in ("model_args", "params", "extra"):
        _check_plain(checkpoint[key], key)

    # through a file object: torch.save(obj, path) names the archive after the (random)
    # temporary file, and the bytes would differ from run to run
    with atomic_file(path) as tmp, open(tmp, "wb") as file:
        torch.save(checkpoint, file)


def load_checkpoint(
    path: str | Path, expected_kind: str, map_location: str | torch.device = "cpu"
) -> LoadedModel:
    """Load a ``save_checkpoint`` file, check its kind and rebuild its model in eval mode."""
    path = Path(path)
    if not path.is_file():
        raise file_error(path, "checkpoint missing; run its train stage first")
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:
        problem = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise file_error(path, f"not a loadable weights-only checkpoint: {problem}") from error
    if not isinstance(checkpoint, dict):
        raise file_error(
            path,
            f"not a loadable weights-only checkpoint: holds a {type(checkpoint).__name__}, "
            "expected the dict save_checkpoint writes",
        )
    missing = [key for key in REQUIRED_KEYS if key not in checkpoint]
    if missing:
        raise file_error(path, f"checkpoint lacks keys {missing}; re-run its train stage")
    if checkpoint["kind"] != expected_kind:
        raise file_error(
            path, f"is a {checkpoint['kind']!r} checkpoint, expected {expected_kind!r}"
        )
    model_args = checkpoint["model_args"]
    try:
        model = build_model(model_args)
        model.load_state_dict(checkpoint["state_dict"])
    except (TypeError, ValueError, RuntimeError) as error:
        raise file_error(
            path, f"weights do not match model_args {model_args}: {error}; re-run its train stage"
        ) from error
    model.to(map_location).eval()
    width, height = checkpoint["input_size"]
    return LoadedModel(
        model=model,
        kind=checkpoint["kind"],
        model_args=model_args,
        target_scale=float(checkpoint["target_scale"]),
        input_size=(int(width), int(height)),
        params=checkpoint["params"],
        extra=checkpoint.get("extra") or {},
    )


def load_any_checkpoint(
    path: str | Path, kinds: tuple[str, ...], map_location: str | torch.device = "cpu"
) -> LoadedModel:
    """Load a checkpoint of whichever of ``kinds`` ``path`` holds."""
    errors = []
    for kind in kinds:
        try:
            return load_checkpoint(path, kind, map_location)
        except DepthloopError as error:
            errors.append(str(error))
    if len(set(errors)) == 1:  # missing or unreadable: the same problem whatever the kind
        raise DepthloopError(errors[0])
    raise file_error(path, f"not a {' or '.join(map(repr, kinds))} checkpoint")
