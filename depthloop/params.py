"""Read and check ``params.yaml``: every section, key and value, with messages that say the fix."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import yaml

from depthloop.errors import DepthloopError

PARAMS_FILE = "params.yaml"


def _positive_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def _non_negative_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _positive_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and value > 0


def _choice(*options: str) -> Callable:
    check = lambda value: value in options  # noqa: E731
    check.expected = f"one of {options}"
    return check


def _kind(check: Callable, expected: str) -> Callable:
    check.expected = expected
    return check


POSITIVE_INT = _kind(_positive_int, "a positive integer")
NON_NEGATIVE_INT = _kind(_non_negative_int, "a non-negative integer")
POSITIVE_NUMBER = _kind(_positive_number, "a positive number")
BOOL = _kind(lambda value: isinstance(value, bool), "true or false")
STRING = _kind(lambda value: isinstance(value, str) and value != "", "a non-empty string")
SPLITS = _kind(
    lambda value: isinstance(value, list) and value and all(isinstance(s, str) for s in value),
    "a non-empty list of split names",
)
FRAME_COUNTS = _kind(
    lambda value: isinstance(value, dict) and value and all(map(_positive_int, value.values())),
    "a mapping split -> positive frame count",
)
ANY = _kind(lambda value: True, "anything")

SCHEMA: dict[str, dict[str, Callable]] = {
    "data": {"source": _choice("synthetic", "cityscapes"), "root": STRING, "splits": SPLITS},
    "synthesize": {
        "width": POSITIVE_INT,
        "height": POSITIVE_INT,
        "seed": NON_NEGATIVE_INT,
        "frames": FRAME_COUNTS,
        "workers": POSITIVE_INT,
        "baseline_m": POSITIVE_NUMBER,
        "fx_px": POSITIVE_NUMBER,
        "max_disparity": POSITIVE_INT,
        "block_size": POSITIVE_INT,
    },
    "prepare": {
        "width": POSITIVE_INT,
        "height": POSITIVE_INT,
        "resize": _choice("nearest", "linear"),
        "panels": NON_NEGATIVE_INT,
    },
    "loop": {"iterations": ANY, "final": POSITIVE_INT},
    "train": {
        "epochs": POSITIVE_INT,
        "batch_size": POSITIVE_INT,
        "lr": POSITIVE_NUMBER,
        "base_width": POSITIVE_INT,
        "depth": POSITIVE_INT,
        "loss": _choice("image", "masked"),
        "target_scale": POSITIVE_NUMBER,
        "seed": NON_NEGATIVE_INT,
        "num_workers": NON_NEGATIVE_INT,
        "nproc": POSITIVE_INT,
        "device": _choice("auto", "cpu", "cuda"),
    },
    "predict": {"batch_size": POSITIVE_INT, "workers": POSITIVE_INT},
    "completion": {
        "use_rgb": BOOL,
        "target": _choice("generation_k", "hidden_measurements"),
        "base_width": POSITIVE_INT,
        "depth": POSITIVE_INT,
        "separable": BOOL,
        "epochs": POSITIVE_INT,
        "batch_size": POSITIVE_INT,
        "lr": POSITIVE_NUMBER,
        "seed": NON_NEGATIVE_INT,
        "timing_frames": POSITIVE_INT,
    },
    "evaluate": {"donor_offset": POSITIVE_INT, "panel_frame": NON_NEGATIVE_INT},
}


def check_loop(loop: dict, source: str = PARAMS_FILE) -> list[int]:
    """Check ``loop.iterations`` is the chain "1": {prev: 0}, "2": {prev: 1}, ...; return the ks."""
    iterations = loop["iterations"]
    if not isinstance(iterations, dict) or not iterations:
        raise DepthloopError(
            f"{source}: loop.iterations must be a non-empty mapping k -> {{prev: k - 1}}"
        )
    ks = []
    for position, (key, item) in enumerate(iterations.items(), start=1):
        if not isinstance(key, str):
            raise DepthloopError(
                f'{source}: loop.iterations key {key!r} must be quoted ("{key}": {{prev: ...}}): '
                "DVC's foreach makes no stages from integer keys"
            )
        if key != str(position) or not isinstance(item, dict) or item.get("prev") != position - 1:
            raise DepthloopError(
                f"{source}: loop.iterations is not a chain: {key}: {item!r}, "
                f'expected "{position}": {{prev: {position - 1}}}'
            )
        ks.append(position)
    if loop["final"] != ks[-1]:
        raise DepthloopError(
            f"{source}: loop.final is {loop['final']} but loop.iterations ends at k = {ks[-1]}; "
            "set loop.final to the last k"
        )
    return ks


def validate(params: dict, source: str = PARAMS_FILE) -> dict:
    """Check sections, keys and values against SCHEMA and the loop chain; return ``params``."""
    if not isinstance(params, dict):
        raise DepthloopError(
            f"{source}: expected a mapping of sections, found {type(params).__name__}"
        )
    unknown_sections = sorted(set(params) - set(SCHEMA))
    if unknown_sections:
        raise DepthloopError(
            f"{source}: unknown section(s) {unknown_sections}; known: {list(SCHEMA)}"
        )
    for section, keys in SCHEMA.items():
        values = params.get(section)
        if not isinstance(values, dict):
            raise DepthloopError(f"{source}: section '{section}' is missing or not a mapping")
        unknown = sorted(f"{section}.{key}" for key in set(values) - set(keys))
        if unknown:
            raise DepthloopError(f"{source}: unknown key(s) {unknown}; known: {sorted(keys)}")
        missing = sorted(f"{section}.{key}" for key in set(keys) - set(values))
        if missing:
            raise DepthloopError(f"{source}: missing key(s) {missing}")
        for key, check in keys.items():
            if not check(values[key]):
                raise DepthloopError(
                    f"{source}: {section}.{key} must be {check.expected}, found {values[key]!r}"
                )
    check_loop(params["loop"], source)
    return params


def load_params(path: str | Path = PARAMS_FILE) -> dict:
    """Read and validate the params file."""
    path = Path(path)
    try:
        params = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise DepthloopError(f"{path}: missing; run from the project root") from None
    except yaml.YAMLError as error:
        raise DepthloopError(f"{path}: not valid YAML ({error})") from None
    return validate(params, str(path))
