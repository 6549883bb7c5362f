"""Save and load U-Net checkpoints that rebuild their model from the stored constructor args."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from depthloop.errors import DepthloopError, file_error
from depthloop.io.atomic import atomic_file
from depthloop.network.encodings import input_channels
from depthloop.network.unet import UNet

# What a checkpoint holds; load_checkpoint refuses a file of another kind.
LOOP_KIND = "disparity_unet"  # the loop's monocular U-Net: left RGB -> disparity
COMPLETION_KIND = "completion_unet"  # the paper's completion U-Net: map with holes -> filled map
GUIDED_KIND = "guided_filler"  # our filler: a residual on the nearest fill and its confidence

KIND_MISMATCH = " checkpoint, expected "  # the middle of the wrong-kind message

REQUIRED_KEYS = ("kind", "model_args", "target_scale", "input_size", "params", "state_dict")
# Types torch.load(weights_only=True) reads back; anything else would make the file unloadable.
PLAIN_TYPES = (str, int, float, bool, type(None), torch.Tensor)
# What a checkpoint may ask to build, checked before anything is allocated: a crafted file must
# not exhaust memory. The pipeline's networks are far inside (widest layer 8 * 2**4 = 128).
MODEL_ARG_BOUNDS = {
    "in_channels": (1, 16),
    "out_channels": (1, 16),
    "base_width": (1, 256),
    "depth": (1, 8),
}
MAX_WIDEST = 2048  # channels of the deepest level, base_width * 2**depth
MAX_INPUT_SIDE = 16384  # px, either side of input_size
# a checkpoint may be a user's own file (``fill --model``), not a stage's: the fix names both
REWRITE = (
    "give a checkpoint depthloop wrote (one of the pipeline's: re-run the stage that writes it)"
)
MISSING_FIX = "check the path (one of the pipeline's: run the stage that writes it first)"
NOT_TRUSTED = f"it is not a depthloop checkpoint and must not be trusted; {REWRITE}"
DIVERGED = "training diverged; re-run its training with a smaller learning rate"


def kind_channels(kind: str, extra: dict[str, Any]) -> tuple[int, int] | None:
    """(input, output) channels of a paper network of ``kind`` (a completion one's input with
    its ``use_rgb``); None for another kind (the guided filler's encoding is checked where it
    is known: ``depthloop.fill.filler.load_filler``)."""
    if kind == LOOP_KIND:
        return input_channels("rgb"), 1
    if kind == COMPLETION_KIND:
        return input_channels("completion", bool(extra.get("use_rgb", False))), 1
    return None


def mislabelled(kind: str, found: tuple[int, int], expected: tuple[int, int]) -> str:
    """The problem of a checkpoint labelled ``kind`` whose network has ``found`` (input,
    output) channels where that kind has ``expected``."""
    return (
        f"is labelled {kind!r}, but its network takes {found[0]} input channel(s) and gives "
        f"{found[1]}, where a {kind!r} network takes {expected[0]} and gives {expected[1]}: its "
        f"label does not match its weights; {REWRITE}"
    )


def network_channels(model_args: dict[str, Any]) -> tuple[int, int]:
    """(input, output) channels of the UNet ``model_args`` describe."""
    return model_args.get("in_channels", 1), model_args.get("out_channels", 1)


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
    weights = model.state_dict().items()
    diverged = [n for n, t in weights if t.is_floating_point() and not t.isfinite().all()]
    if diverged:
        raise ValueError(f"weights {diverged[:3]} hold NaN or inf; not saved (training diverged)")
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


def _bounded_int(value: Any, low: int, high: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def _check_stored(checkpoint: dict) -> str | None:
    """What is wrong with a loaded checkpoint's stored values and the fix, or None (no build)."""
    model_args = checkpoint["model_args"]
    if not isinstance(model_args, dict) or not set(model_args) <= {*MODEL_ARG_BOUNDS, "separable"}:
        known = sorted([*MODEL_ARG_BOUNDS, "separable"])
        return f"model_args {model_args!r} are not the UNet's {known}: {NOT_TRUSTED}"
    for name, (low, high) in MODEL_ARG_BOUNDS.items():
        if name in model_args and not _bounded_int(model_args[name], low, high):
            found, expected = model_args[name], f"an int in {low}..{high}"
            return f"model_args.{name} is {found!r}, expected {expected}: {NOT_TRUSTED}"
    if not isinstance(model_args.get("separable", False), bool):
        found = model_args["separable"]
        return f"model_args.separable is {found!r}, expected true or false: {NOT_TRUSTED}"
    widest = model_args.get("base_width", 16) * 2 ** model_args.get("depth", 4)
    if widest > MAX_WIDEST:
        return (
            f"model_args ask for {widest} channels at the deepest level (at most {MAX_WIDEST}): "
            f"{NOT_TRUSTED}"
        )
    size = checkpoint["input_size"]
    if not (
        isinstance(size, list | tuple)
        and len(size) == 2
        and all(_bounded_int(side, 1, MAX_INPUT_SIDE) for side in size)
    ):
        expected = f"(width, height) ints in 1..{MAX_INPUT_SIDE}"
        return f"input_size is {size!r}, expected {expected}: {NOT_TRUSTED}"
    scale = checkpoint["target_scale"]
    if not (
        isinstance(scale, int | float)
        and not isinstance(scale, bool)
        and math.isfinite(scale)
        and scale > 0
    ):
        return f"target_scale is {scale!r}, expected a finite number > 0: {DIVERGED}"
    state = checkpoint["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(t, torch.Tensor) for t in state.values()):
        return f"state_dict is not a mapping of names to tensors: {NOT_TRUSTED}"
    bad = [name for name, t in state.items() if t.is_floating_point() and not t.isfinite().all()]
    if bad:
        return f"weights {bad[:3]} hold NaN or inf: {DIVERGED}"
    return None


def _check_label(checkpoint: dict) -> str | None:
    """What is wrong when a checkpoint's kind label does not match its network's channels
    (e.g. guided weights labelled a completion network), or None."""
    kind, model_args = checkpoint["kind"], checkpoint["model_args"]
    extra = checkpoint.get("extra")
    expected = kind_channels(kind, extra if isinstance(extra, dict) else {})
    found = network_channels(model_args)
    if expected is None or found == expected:
        return None
    return mislabelled(kind, found, expected)


def load_checkpoint(
    path: str | Path, expected_kind: str, map_location: str | torch.device = "cpu"
) -> LoadedModel:
    """Load a ``save_checkpoint`` file, check its kind and rebuild its model in eval mode.

    Every stored value is checked before the network is built, and the weight shapes on the
    meta device, so a damaged or crafted file is refused without allocating its network.
    """
    path = Path(path)
    if path.is_dir():
        raise file_error(path, "is a folder, not a checkpoint; give the path of the .pt file")
    if not path.is_file():
        raise file_error(path, f"checkpoint missing; {MISSING_FIX}")
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:
        # torch's own message suggests weights_only=False, which would run the file's code
        raise file_error(
            path,
            f"not a loadable weights-only checkpoint ({type(error).__name__}): {NOT_TRUSTED}",
        ) from None
    if not isinstance(checkpoint, dict):
        raise file_error(
            path,
            f"not a loadable weights-only checkpoint: holds a {type(checkpoint).__name__}, not "
            f"the dict save_checkpoint writes: {NOT_TRUSTED}",
        )
    missing = [key for key in REQUIRED_KEYS if key not in checkpoint]
    if missing:
        raise file_error(path, f"checkpoint lacks keys {missing}; {REWRITE}")
    if checkpoint["kind"] != expected_kind:
        raise file_error(
            path,
            f"is a {checkpoint['kind']!r}{KIND_MISMATCH}{expected_kind!r}; give a "
            f"{expected_kind!r} checkpoint (the train stage of that kind writes one)",
        )
    problem = _check_stored(checkpoint) or _check_label(checkpoint)
    if problem is not None:
        raise file_error(path, problem)
    model_args = checkpoint["model_args"]
    try:
        with torch.device("meta"):
            shapes = {name: t.shape for name, t in build_model(model_args).state_dict().items()}
        stored = {name: t.shape for name, t in checkpoint["state_dict"].items()}
        if shapes != stored:
            raise ValueError("the stored weights have other names or shapes")
        model = build_model(model_args)
        model.load_state_dict(checkpoint["state_dict"])
    except (TypeError, ValueError, RuntimeError) as error:
        raise file_error(
            path, f"weights do not match model_args {model_args}: {error}; {REWRITE}"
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
    # what is wrong with the file beyond holding another kind: missing, unreadable, or the
    # problem of the one kind it does hold
    problems = {error for error in errors if KIND_MISMATCH not in error}
    if len(problems) == 1 or len(set(errors)) == 1:
        raise DepthloopError((problems or set(errors)).pop())
    raise file_error(path, f"not a {' or '.join(map(repr, kinds))} checkpoint")
