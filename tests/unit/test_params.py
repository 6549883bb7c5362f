"""params.yaml validation: the shipped file passes typed, each mistake gives its message."""

from __future__ import annotations

import copy
import pickle
import re

import pytest
import yaml

from depthloop.errors import DepthloopError
from depthloop.params import load_params, validate
from tests.helpers import ROOT


@pytest.fixture
def params():
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def test_shipped_params_are_valid():
    params = load_params(ROOT / "params.yaml")
    assert params.loop.final == 5 and params.loop.ks == [1, 2, 3, 4, 5]
    assert params.train.epochs == 8 and params.completion.use_rgb is False


def _types(value):
    """The value's structure with every leaf replaced by its type (1 and 1.0 differ)."""
    if isinstance(value, dict):
        return [(key, _types(item)) for key, item in value.items()]
    if isinstance(value, list):
        return [_types(item) for item in value]
    return type(value)


def test_every_section_dumps_as_params_yaml_reads_it(params):
    # checkpoints store a section's dump: same keys, order, values and types as the YAML
    typed = load_params(ROOT / "params.yaml")
    for name, section in params.items():
        dumped = getattr(typed, name).plain()
        assert dumped == section, name
        assert _types(dumped) == _types(section), name
        assert _types(getattr(typed, name).model_dump()) == _types(section), name


def test_stored_sections_pickle_to_the_bytes_of_the_yaml(params):
    # as a checkpoint stores them: model_args beside params, sharing key names
    typed = load_params(ROOT / "params.yaml")
    model_args = {"base_width": 8, "depth": 4, "separable": True}

    def stored(train, completion):
        return pickle.dumps(
            {"model_args": model_args, "params": {"train": train, "completion": completion}},
            protocol=2,
        )

    assert stored(typed.train.plain(), typed.completion.plain()) == stored(
        params["train"], params["completion"]
    )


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
        (("train", "epochs"), True, "train.epochs must be a positive integer, found True"),
        (("train", "epochs"), 8.0, "train.epochs must be a positive integer, found 8.0"),
        (("train", "epochs"), "8", "train.epochs must be a positive integer, found '8'"),
        (("train", "lr"), True, "train.lr must be a positive number, found True"),
        (("train", "lr"), "1e-3x", "train.lr must be a positive number, found '1e-3x'"),
        (("completion", "use_rgb"), 1, "completion.use_rgb must be true or false, found 1"),
        (("synthesize", "frames"), {"train": 0}, "synthesize.frames must be a mapping split"),
        (("data", "splits"), [], "data.splits must be a non-empty list of split names"),
        (("data",), ["train"], r"section 'data' must be a mapping of keys, found \['train'\]"),
    ],
)
def test_invalid_params_name_the_key(params, path, value, message):
    with pytest.raises(DepthloopError, match=message):
        validate(edited(params, path, value))


def test_every_problem_in_one_message(params):
    params = edited(edited(params, ("train", "epochs"), 0), ("predict", "workrs"), 2)
    with pytest.raises(DepthloopError) as raised:
        validate(params)
    message = str(raised.value)
    assert "unknown key(s) ['predict.workrs']" in message
    assert "train.epochs must be a positive integer, found 0" in message
    assert "\n" not in message


def test_missing_key_and_not_yaml(params, tmp_path):
    del params["train"]["seed"]
    with pytest.raises(DepthloopError, match=r"missing key\(s\) \['train.seed'\]: add them"):
        validate(params)
    bad = tmp_path / "params.yaml"
    bad.write_text("train: [unclosed")
    with pytest.raises(
        DepthloopError, match=f"^{re.escape(str(bad))}: not valid YAML \\(line 1, column 17: "
    ) as e:
        load_params(bad)
    assert "\n" not in str(e.value)


def test_params_that_are_not_utf8_name_the_file(tmp_path):
    bad = tmp_path / "params.yaml"
    bad.write_bytes((ROOT / "params.yaml").read_bytes() + "# caf\xe9\n".encode("latin-1"))
    with pytest.raises(
        DepthloopError, match=f"^{re.escape(str(bad))}: not UTF-8 text \\(byte 0xe9 "
    ) as e:
        load_params(bad)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(("written", "value"), [("1e9", 1e9), ("2E-4", 2e-4), ("1.0e9", 1e9)])
def test_exponent_without_a_dot_is_a_number(tmp_path, written, value):
    # YAML 1.1 reads 1e9 (no dot) as the string '1e9'; the user means the number
    text = (ROOT / "params.yaml").read_text().replace("lr: 0.001 ", f"lr: {written} ", 1)
    assert f"lr: {written} " in text
    path = tmp_path / "params.yaml"
    path.write_text(text)
    lr = load_params(path).train.lr
    assert lr == value and isinstance(lr, float)


def test_an_integer_for_a_number_reads_as_a_float(params):
    typed = validate(edited(params, ("train", "target_scale"), 32))
    assert typed.train.target_scale == 32.0 and isinstance(typed.train.target_scale, float)
