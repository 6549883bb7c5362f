"""A checkpoint whose kind label does not match its weights (guided weights labelled a
completion or loop network) is refused at load, with one clear error, on every path."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from depthloop.command.export import export_checkpoint
from depthloop.command.fill import fill_tree
from depthloop.command.fillers import load_filler
from depthloop.command.predict import predict_tree
from depthloop.errors import DepthloopError
from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, LOOP_KIND, load_checkpoint
from tests.helpers import run_cli, tiny_guided_checkpoint, tiny_loop_checkpoint, write_tiny_tree

MISLABELLED = "label does not match its weights"


def relabelled(source: Path, kind: str, path: Path) -> Path:
    """``source``'s checkpoint saved under another kind label, as a user might."""
    checkpoint = torch.load(source, weights_only=True)
    checkpoint["kind"] = kind
    torch.save(checkpoint, path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("labels")
    write_tiny_tree(folder / "tree", {"test": 1})
    guided = tiny_guided_checkpoint(folder / "guided.pt")
    loop = tiny_loop_checkpoint(folder / "loop.pt")
    return {
        "tree": folder / "tree",
        "as_completion": relabelled(guided, COMPLETION_KIND, folder / "as_completion.pt"),
        "as_loop": relabelled(guided, LOOP_KIND, folder / "as_loop.pt"),
        "loop_as_completion": relabelled(loop, COMPLETION_KIND, folder / "loop_as_compl.pt"),
        "loop_as_guided": relabelled(loop, GUIDED_KIND, folder / "loop_as_guided.pt"),
    }


@pytest.mark.parametrize(
    "name", ["as_completion", "as_loop", "loop_as_completion", "loop_as_guided"]
)
def test_load_filler_refuses_a_mislabelled_checkpoint(files, name):
    with pytest.raises(DepthloopError, match=f"{files[name].name}: is labelled .*{MISLABELLED}"):
        load_filler(files[name])


@pytest.mark.parametrize(
    ("name", "option"),
    [("as_completion", "model"), ("as_loop", "model"), ("as_loop", "loop_model")],
)
def test_fill_refuses_a_mislabelled_checkpoint(files, tmp_path, name, option):
    with pytest.raises(DepthloopError, match=MISLABELLED):
        fill_tree(files["tree"], tmp_path / "out", **{option: files[name]})
    assert not (tmp_path / "out").exists()


def test_predict_refuses_a_mislabelled_checkpoint(files, tmp_path):
    with pytest.raises(DepthloopError, match=MISLABELLED):
        predict_tree(files["tree"], tmp_path / "out", files["as_loop"])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["as_completion", "as_loop"])
def test_export_onnx_refuses_a_mislabelled_checkpoint(files, tmp_path, name, capsys):
    out = tmp_path / "model.onnx"
    with pytest.raises(DepthloopError, match=MISLABELLED):
        export_checkpoint(files[name], out)
    assert run_cli(["export-onnx", files[name], out]) == 2
    assert MISLABELLED in capsys.readouterr().err
    assert not out.exists()


def test_a_checkpoint_labelled_as_its_weights_loads(files, tmp_path):
    loaded = load_checkpoint(tiny_loop_checkpoint(tmp_path / "loop.pt"), LOOP_KIND)
    assert loaded.kind == LOOP_KIND
