"""The API validates its arguments as the command does: ``DepthloopError`` with the message
the command prints for the same value (``depthloop.command.arguments``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from depthloop.command.export import export_checkpoint
from depthloop.command.fill import fill_tree
from depthloop.command.fillers import load_filler
from depthloop.command.measure import measure_tree
from depthloop.command.predict import predict_tree
from depthloop.errors import DepthloopError
from tests.helpers import run_cli, tiny_loop_checkpoint, write_tiny_tree


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("args") / "tree"
    write_tiny_tree(root, {"test": 1})
    return root


@pytest.fixture(scope="module")
def loop(tmp_path_factory) -> Path:
    return tiny_loop_checkpoint(tmp_path_factory.mktemp("loop") / "loop.pt")


FILL_CASES = {
    "shard tuple": ({"shard": (0, 2)}, "--shard (0, 2): give I/N with 0 <= I < N"),
    "shard int": ({"shard": 1}, "--shard 1: give I/N with 0 <= I < N"),
    "splits string": ({"splits": "test"}, "argument --splits: give a list of split names"),
    "runtime": (
        {"runtime": "tensorrt"},
        "argument --runtime: invalid choice: 'tensorrt' (choose from 'auto', 'torch', "
        "'onnxruntime')",
    ),
    "device": (
        {"device": "gpu"},
        "argument --device: invalid choice: 'gpu' (choose from 'auto', 'cpu', 'cuda')",
    ),
    "resize": (
        {"resize": "cubic"},
        "argument --resize: invalid choice: 'cubic' (choose from 'nearest', 'linear')",
    ),
    "method": (
        {"method": "magic"},
        "argument --method: invalid choice: 'magic' (choose from 'guided', 'completion'",
    ),
    "overwrite": ({"overwrite": "yes"}, "argument --overwrite: give True or False, got 'yes'"),
    "level -1": ({"confidence_level": -1}, "argument --confidence-level: must be a positive"),
    "level nan": ({"confidence_level": float("nan")}, "must be a positive number, got nan"),
    "level inf": ({"confidence_level": float("inf")}, "must be a positive number, got inf"),
    "level 0": ({"confidence_level": 0}, "must be a positive number, got 0"),
    "level string": ({"confidence_level": "1"}, "argument --confidence-level: must be a number"),
}


@pytest.mark.parametrize("case", FILL_CASES)
def test_fill_tree_refuses_what_the_command_refuses(tree, tmp_path, case):
    kwargs, message = FILL_CASES[case]
    if "confidence_level" in kwargs:
        kwargs = kwargs | {"confidence": tmp_path / "conf"}
    with pytest.raises(DepthloopError, match=_literal(message)):
        fill_tree(tree, tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("flag", "value", "keyword", "api_value"),
    [
        ("--device", "gpu", "device", "gpu"),
        ("--resize", "cubic", "resize", "cubic"),
        ("--runtime", "tensorrt", "runtime", "tensorrt"),
        ("--method", "magic", "method", "magic"),
        ("--confidence-level", "-1", "confidence_level", -1.0),
        ("--confidence-level", "0", "confidence_level", 0.0),
    ],
)
def test_the_api_and_the_command_say_the_same(
    tree, tmp_path, capsys, flag, value, keyword, api_value
):
    out, conf = tmp_path / "out", tmp_path / "conf"
    assert run_cli(["fill", tree, out, "--confidence", conf, f"{flag}={value}"]) == 2
    printed = capsys.readouterr().err
    with pytest.raises(DepthloopError) as error:
        fill_tree(tree, out, confidence=conf, **{keyword: api_value})
    assert str(error.value) in printed


def test_predict_tree_refuses_what_the_command_refuses(tree, loop, tmp_path):
    for kwargs, message in (
        ({"shard": (0, 2)}, "--shard (0, 2): give I/N"),
        ({"splits": "test"}, "argument --splits: give a list"),
        ({"device": "gpu"}, "argument --device: invalid choice: 'gpu'"),
    ):
        with pytest.raises(DepthloopError, match=_literal(message)):
            predict_tree(tree, tmp_path / "out", loop, **kwargs)
    assert not (tmp_path / "out").exists()


def test_measure_tree_refuses_what_the_command_refuses(tree, tmp_path):
    for kwargs, message in (
        ({"shard": (0, 2)}, "--shard (0, 2): give I/N"),
        ({"splits": "test"}, "argument --splits: give a list"),
        ({"overwrite": "yes"}, "argument --overwrite: give True or False, got 'yes'"),
    ):
        with pytest.raises(DepthloopError, match=_literal(message)):
            measure_tree(tree, None, tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("keyword", "value", "message"),
    [
        ("width", 0, "argument --width: must be a positive integer, got 0"),
        ("height", 0, "argument --height: must be a positive integer, got 0"),
        ("width", 1.5, "argument --width: must be a positive integer, got 1.5"),
        ("width", -3, "argument --width: must be a positive integer, got -3"),
        ("width", True, "argument --width: must be a positive integer, got True"),
    ],
)
def test_export_checkpoint_refuses_a_size_the_command_refuses(
    loop, tmp_path, keyword, value, message
):
    out = tmp_path / "m.onnx"
    with pytest.raises(DepthloopError, match=_literal(message)):
        export_checkpoint(loop, out, **{keyword: value})
    assert not out.exists()


def test_the_command_refuses_width_0_with_the_same_message(loop, tmp_path, capsys):
    assert run_cli(["export-onnx", loop, tmp_path / "m.onnx", "--width", "0"]) == 2
    assert "argument --width: must be a positive integer, got 0" in capsys.readouterr().err


def _literal(message: str) -> str:
    import re

    return re.escape(message)


def test_load_filler_refuses_an_unknown_device_or_runtime(tmp_path):
    from tests.helpers import tiny_guided_checkpoint

    guided = tiny_guided_checkpoint(tmp_path / "guided.pt")
    with pytest.raises(DepthloopError, match="device is 'gpu': give one of auto, cpu, cuda"):
        load_filler(guided, device="gpu")
    with pytest.raises(DepthloopError, match="runtime 'tensorrt': give one of"):
        load_filler(guided, runtime="tensorrt")
