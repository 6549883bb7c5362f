"""params.yaml validation: the shipped file passes, each mistake gives its message."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from depthloop.errors import DepthloopError
from depthloop.params import load_params, validate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def params():
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def test_shipped_params_are_valid():
    assert load_params(ROOT / "params.yaml")["loop"]["final"] == 5


def edited(params, path, value):
    params = copy.deepcopy(params)
    *sections, key = path
    node = params
    for section in sections:
        node = node[section]
    node[key] = value
    return params


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("train", "epochs"), 0, "train.epochs must be a positive integer, found 0"),
        (("train", "epochs"), -3, "train.epochs must be a positive integer, found -3"),
        (("train", "lr"), "fast", "train.lr must be a positive number"),
        (("train", "loss"), "l1", r"train.loss must be one of \('image', 'masked'\)"),
        (("train", "epoch"), 3, r"unknown key\(s\) \['train.epoch'\]"),
        (("trian",), {}, r"unknown section\(s\) \['trian'\]"),
        (("loop", "iterations"), {}, "loop.iterations must be a non-empty mapping"),
        (("loop", "iterations"), {"1": {"prev": 0}, "3": {"prev": 1}}, "is not a chain: 3"),
        (("loop", "iterations"), {1: {"prev": 0}}, "key 1 must be quoted"),
        (("loop", "final"), 4, "loop.final is 4 but loop.iterations ends at k = 5"),
        (("data", "source"), "kitti", "data.source must be one of"),
    ],
)
def test_invalid_params_name_the_key(params, path, value, message):
    with pytest.raises(DepthloopError, match=message):
        validate(edited(params, path, value))


def test_missing_key_and_not_yaml(params, tmp_path):
    del params["train"]["seed"]
    with pytest.raises(DepthloopError, match=r"missing key\(s\) \['train.seed'\]"):
        validate(params)
    bad = tmp_path / "params.yaml"
    bad.write_text("train: [unclosed")
    with pytest.raises(DepthloopError, match="not valid YAML"):
        load_params(bad)
