"""``depthloop fill`` / ``predict`` on a tiny tree at twice the model size, and its bad inputs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml

from depthloop.fill.classical import fill_background
from depthloop.fill.confidence import TABLE_VERSION, scale_from_confidence
from depthloop.fill.filler import decode_confidence
from depthloop.fill.stereo import fill_stereo_background
from depthloop.io.cityscapes import (
    Frame,
    decode_disparity,
    encode_disparity,
    frame_path,
    read_disparity,
    read_rgb,
    write_png,
)
from depthloop.io.guards import MARKER
from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND
from depthloop.network.unet import UNet
from tests.helpers import (
    ROOT,
    TINY_CAMERA,
    output_bias,
    save_tiny_checkpoint,
    tiny_confidence_table,
    tiny_frame_arrays,
    tiny_guided_checkpoint,
    tree_files,
)
from tests.helpers import run_cli as run

NATIVE_W, NATIVE_H = 64, 32  # twice the model size: resizing both ways is exercised
MODEL_SIZE = (32, 16)
TARGET_SCALE = 32.0
CONSTANT = 0.25  # network output of the constant models: 8 px at 32 wide, 16 px at 64 wide
FRAMES = [Frame("test", "lindau", 0, 0), Frame("val", "ulm", 3, 7)]


def tiny_checkpoint(path: Path, kind: str, in_channels: int, constant: float | None = None):
    """A random tiny U-Net checkpoint; ``constant`` makes its output that value everywhere."""
    torch.manual_seed(0)
    args: dict[str, Any] = {"in_channels": in_channels, "out_channels": 1, "base_width": 4}
    args |= {"depth": 2, "separable": False}
    model = UNet(**args).eval()
    with torch.no_grad():
        output_bias(model).fill_(0.2)  # about 6 px: most holes get a positive prediction
        if constant is not None:
            model.outc.weight.zero_()
            output_bias(model).fill_(constant)
    return save_tiny_checkpoint(path, model, kind, args, MODEL_SIZE, TARGET_SCALE)


@pytest.fixture
def tree(tmp_path) -> Path:
    """Two 64x32 frames (about half holes) with RGB and camera files."""
    root = tmp_path / "cityscapes"
    for seed, frame in enumerate(FRAMES):
        rgb, measured, _ = tiny_frame_arrays(seed, NATIVE_W, NATIVE_H)
        write_png(frame_path(root, "leftImg8bit", frame), rgb)
        write_png(frame_path(root, "disparity", frame), measured)
        camera = frame_path(root, "camera", frame)
        camera.parent.mkdir(parents=True, exist_ok=True)
        camera.write_text(json.dumps(TINY_CAMERA.to_dict()))
    return root


@pytest.fixture
def models(tmp_path) -> dict[str, Path]:
    folder = tmp_path / "models"
    return {
        "completion": tiny_checkpoint(folder / "completion.pt", COMPLETION_KIND, 2),
        "constant": tiny_checkpoint(folder / "constant.pt", COMPLETION_KIND, 2, CONSTANT),
        "loop": tiny_checkpoint(folder / "unet.pt", LOOP_KIND, 3),
        "loop_constant": tiny_checkpoint(folder / "unet_c.pt", LOOP_KIND, 3, CONSTANT),
    }


def disparity(root: Path, frame: Frame) -> Path:
    return frame_path(root, "disparity", frame)


def test_fill_tree_keeps_measured_pixels_and_fills_every_hole(tree, models, tmp_path):
    out = tmp_path / "filled"
    assert run(["fill", tree, out, "--model", models["constant"]]) == 0
    # 8 px at the model's 32 px width is 16 px at the native 64 px width
    expected_hole = encode_disparity(np.float32(CONSTANT * TARGET_SCALE * NATIVE_W / MODEL_SIZE[0]))
    for frame in FRAMES:
        measured = read_disparity(disparity(tree, frame))
        filled = read_disparity(disparity(out, frame))
        assert filled.dtype == np.uint16 and filled.shape == (NATIVE_H, NATIVE_W)
        valid = measured > 0
        assert 0.3 < (~valid).mean() < 0.7
        np.testing.assert_array_equal(filled[valid], measured[valid])
        assert np.all(filled[~valid] == expected_hole)
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "disparity"]


def test_fill_single_file_equals_tree_and_keeps_measured(tree, models, tmp_path):
    assert run(["fill", tree, tmp_path / "tree_out", "--model", models["completion"]]) == 0
    frame = FRAMES[1]
    single = tmp_path / "one" / "filled.png"
    assert run(["fill", disparity(tree, frame), single, "--model", models["completion"]]) == 0
    filled = read_disparity(single)
    np.testing.assert_array_equal(filled, read_disparity(disparity(tmp_path / "tree_out", frame)))
    measured = read_disparity(disparity(tree, frame))
    np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
    holes = measured == 0
    assert (filled[holes] > 0).mean() > 0.5  # the random net with bias 0.2 covers most holes
    assert np.all(filled[filled != measured] > 0)  # only holes change, and only to a value


def test_fill_with_loop_model_reads_rgb(tree, models, tmp_path):
    frame = FRAMES[0]
    out = tmp_path / "filled.png"
    rgb = frame_path(tree, "leftImg8bit", frame)
    argv = ["fill", disparity(tree, frame), out, "--loop-model", models["loop_constant"]]
    assert run([*argv, "--rgb", rgb]) == 0
    measured = read_disparity(disparity(tree, frame))
    filled = read_disparity(out)
    np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
    assert np.all(filled[measured == 0] == encode_disparity(np.float32(16.0)))


def test_predict_writes_native_resolution_tree(tree, models, tmp_path):
    only_val = tmp_path / "pred_val"
    assert run(["predict", tree, only_val, "--loop-model", models["loop"], "--splits", "val"]) == 0
    assert not disparity(only_val, FRAMES[0]).exists() and disparity(only_val, FRAMES[1]).exists()
    out = tmp_path / "pred"
    assert run(["predict", tree, out, "--loop-model", models["loop_constant"]]) == 0
    for frame in FRAMES:
        predicted = read_disparity(disparity(out, frame))
        assert predicted.shape == (NATIVE_H, NATIVE_W)
        assert np.all(predicted == encode_disparity(np.float32(16.0)))


def test_overwrite_is_needed_and_replaces(tree, models, tmp_path, capsys):
    out = tmp_path / "filled"
    assert run(["fill", tree, out, "--model", models["constant"]]) == 0
    (out / "stale.txt").write_text("old")
    assert run(["fill", tree, out, "--model", models["constant"]]) == 2
    assert f"depthloop: error: {out}: exists; pass --overwrite" in capsys.readouterr().err
    assert run(["fill", tree, out, "--model", models["constant"], "--overwrite"]) == 0
    assert not (out / "stale.txt").exists()


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-40])


def _not_png(path: Path) -> None:
    path.write_text("not an image")


def _garbled(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[40:-40] = bytes(len(data) - 80)  # PNG signature and end kept, image data zeroed
    path.write_bytes(bytes(data))


def _eight_bit(path: Path) -> None:
    write_png(path, np.zeros((NATIVE_H, NATIVE_W, 3), np.uint8))


# case -> (file to damage, damage, problem in the message, network flag, model, with --rgb);
# the RGB passed with --rgb is half the disparity's size, so it only passes when unread.
COMPLETION = ("--model", "completion")
LOOP = ("--loop-model", "loop")
BAD_INPUTS = {
    "missing input": ("input", Path.unlink, "missing", *COMPLETION, False),
    "undecodable png": ("input", _garbled, "damaged PNG", *COMPLETION, False),
    "not a png": ("input", _not_png, "not a PNG file", *COMPLETION, False),
    "truncated png": ("input", _truncate, "truncated PNG", *COMPLETION, False),
    "8-bit disparity": ("input", _eight_bit, "expected a 16-bit", *COMPLETION, False),
    "missing rgb": ("input", None, "reads the RGB image; pass --rgb", *LOOP, False),
    "size mismatch": ("input", None, "does not match its RGB image", *LOOP, True),
    "missing checkpoint": ("model", Path.unlink, "checkpoint missing", *COMPLETION, False),
    "not a checkpoint": ("model", _not_png, "not a loadable", *COMPLETION, False),
    "wrong kind": ("model", None, "expected 'disparity_unet'", "--loop-model", "completion", False),
}


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_input_exits_2_naming_the_file_and_writes_nothing(tree, models, tmp_path, capsys, case):
    damaged, damage, problem, flag, network, with_rgb = BAD_INPUTS[case]
    files = {"input": tmp_path / "in_disparity.png", "model": tmp_path / "in_model.pt"}
    shutil.copy(disparity(tree, FRAMES[0]), files["input"])
    shutil.copy(models[network], files["model"])
    if damage is not None:
        damage(files[damaged])
    small_rgb = tmp_path / "in_rgb.png"
    write_png(small_rgb, np.zeros((NATIVE_H // 2, NATIVE_W // 2, 3), np.uint8))
    out_dir = tmp_path / "out"
    argv = ["fill", files["input"], out_dir / "filled.png", flag, files["model"]]
    code = run(argv + (["--rgb", small_rgb] if with_rgb else []))
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"depthloop: error: {files[damaged]}: "), err
    assert problem in err
    assert "Traceback" not in err
    assert not out_dir.exists() or list(out_dir.iterdir()) == []


def test_bad_frame_in_tree_leaves_no_output(tree, models, tmp_path, capsys):
    broken = disparity(tree, FRAMES[1])  # the last frame: the first one is written before it fails
    _truncate(broken)
    assert run(["fill", tree, tmp_path / "filled", "--model", models["completion"]]) == 2
    last_line = capsys.readouterr().err.splitlines()[-1]  # after the progress bar
    assert last_line.startswith(f"depthloop: error: {broken}: truncated PNG")
    assert list(tmp_path.glob("*filled*")) == []


def test_tree_disparity_without_left_image_is_an_error(tree, models, tmp_path, capsys):
    orphan = disparity(tree, Frame("test", "lindau", 0, 1))
    write_png(orphan, np.ones((NATIVE_H, NATIVE_W), np.uint16))
    assert run(["fill", tree, tmp_path / "filled", "--model", models["completion"]]) == 2
    assert capsys.readouterr().err.startswith(f"depthloop: error: {orphan}: no left image")
    assert not (tmp_path / "filled").exists()


@pytest.mark.parametrize("where", ["same", "inside", "holds"])
def test_output_overlapping_input_is_refused(tree, models, where, capsys):
    out = {"same": tree, "inside": tree / "filled", "holds": tree.parent}[where]
    assert run(["fill", tree, out, "--model", models["completion"], "--overwrite"]) == 2
    assert "is, holds or lies inside the input" in capsys.readouterr().err
    assert not (tree / "filled").exists()
    assert read_disparity(disparity(tree, FRAMES[0])).shape == (NATIVE_H, NATIVE_W)


def with_right_views(tree: Path) -> Path:
    """``tree`` with a right view per frame (the left one moved 2 px: a plane at 2 px)."""
    for frame in FRAMES:
        left = read_rgb(frame_path(tree, "leftImg8bit", frame))
        write_png(frame_path(tree, "rightImg8bit", frame), np.roll(left, -2, axis=1))
    return tree


def stereo_expected(tree: Path, frame: Frame) -> np.ndarray:
    views = [read_rgb(frame_path(tree, kind, frame)) for kind in ("leftImg8bit", "rightImg8bit")]
    measured = decode_disparity(read_disparity(disparity(tree, frame)))
    return encode_disparity(fill_stereo_background(*measured, *views))


def test_default_method_with_right_views_is_stereo_background(tree, tmp_path, capsys):
    with_right_views(tree)
    assert run(["fill", tree, tmp_path / "filled"]) == 0  # no checkpoint needed
    assert "with stereo_background into" in capsys.readouterr().out
    for frame in FRAMES:
        filled = read_disparity(disparity(tmp_path / "filled", frame))
        np.testing.assert_array_equal(filled, stereo_expected(tree, frame))


def test_default_method_without_right_views_is_the_background_fill(tree, tmp_path, capsys):
    assert run(["fill", tree, tmp_path / "filled"]) == 0
    out = capsys.readouterr().out
    assert "with background into" in out
    assert "(INPUT has no rightImg8bit/: the default, stereo_background, reads the right" in out
    for frame in FRAMES:
        measured = read_disparity(disparity(tree, frame))
        filled = read_disparity(disparity(tmp_path / "filled", frame))
        expected = encode_disparity(fill_background(*decode_disparity(measured)))
        np.testing.assert_array_equal(filled, expected)


def test_stereo_background_of_one_file_reads_right(tree, tmp_path, capsys):
    with_right_views(tree)
    frame = FRAMES[0]
    views = [frame_path(tree, kind, frame) for kind in ("leftImg8bit", "rightImg8bit")]
    out = tmp_path / "one.png"
    assert run(["fill", disparity(tree, frame), out, "--rgb", views[0], "--right", views[1]]) == 0
    assert "with stereo_background into" in capsys.readouterr().out
    np.testing.assert_array_equal(read_disparity(out), stereo_expected(tree, frame))
    argv = ["fill", disparity(tree, frame), tmp_path / "two.png", "--method", "stereo_background"]
    assert run([*argv, "--rgb", views[0]]) == 2
    assert "reads the right view; pass --right PATH" in capsys.readouterr().err
    assert run(["fill", disparity(tree, frame), tmp_path / "two.png", "--right", views[1]]) == 2
    assert "reads the RGB image; pass --rgb PATH" in capsys.readouterr().err
    nearest = ["fill", disparity(tree, frame), tmp_path / "two.png", "--method", "nearest"]
    assert run([*nearest, "--right", views[1]]) == 2
    assert (
        "the nearest filler does not read the right view; drop --right" in capsys.readouterr().err
    )
    assert run(["fill", tree, tmp_path / "tree", "--right", views[1]]) == 2
    assert "--right is for one disparity file; a tree has rightImg8bit/" in capsys.readouterr().err
    assert not (tmp_path / "two.png").exists() and not (tmp_path / "tree").exists()


def test_stereo_background_names_a_frame_without_its_right_view(tree, tmp_path, capsys):
    with_right_views(tree)
    frame_path(tree, "rightImg8bit", FRAMES[1]).unlink()
    assert run(["fill", tree, tmp_path / "filled"]) == 2
    err = capsys.readouterr().err
    assert "rightImg8bit" in err and FRAMES[1].stem in err and "missing" in err
    assert not (tmp_path / "filled").exists()


def test_guided_method_fills_with_its_confidence(tree, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the guided checkpoint is where the pipeline writes it
    tiny_guided_checkpoint(tmp_path / "experiments/guided/models/gt.pt")
    args = ["fill", tree, tmp_path / "filled", "--method", "guided"]
    # its confidence is calibrated by the table: without one it is refused before any output
    assert run([*args, "--confidence", tmp_path / "conf"]) == 2
    err = capsys.readouterr().err
    assert "models/confidence.json: missing: --confidence with the guided filler" in err
    assert "--confidence-table" in err and not (tmp_path / "filled").exists()
    assert run([*args, "--confidence", tmp_path / "conf", "--confidence-table", "typo.json"]) == 2
    assert "typo.json: missing" in capsys.readouterr().err  # a table given is not where it said
    table = tiny_confidence_table(tmp_path / "elsewhere.json")
    assert run([*args, "--confidence-table", table]) == 2  # nothing reads it without --confidence
    assert "drop --confidence-table" in capsys.readouterr().err
    assert not (tmp_path / "filled").exists()
    assert run([*args, "--confidence", tmp_path / "conf", "--confidence-table", table]) == 0
    for frame in FRAMES:
        measured = read_disparity(disparity(tree, frame))
        filled = read_disparity(disparity(tmp_path / "filled", frame))
        confidence = read_disparity(disparity(tmp_path / "conf", frame))  # same layout, uint16
        assert filled.shape == measured.shape == confidence.shape  # native resolution
        np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
        assert (filled > 0).all()
        assert np.all(confidence[measured > 0] == 65535)
        assert np.all(confidence[measured == 0] < 65535)


def test_gated_keeps_the_default_where_the_table_expects_less_error(
    tree, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)  # the checkpoint and the table are where the pipeline writes
    tiny_guided_checkpoint(tmp_path / "experiments/guided/models/gt.pt")
    args = ["fill", tree, tmp_path / "gated", "--method", "guided", "--gated"]
    assert run(args) == 2 and "models/confidence.json: missing: --gated" in capsys.readouterr().err
    assert not (tmp_path / "gated").exists()
    tiny_confidence_table(tmp_path / "models/confidence.json", 0.0)  # always surer
    assert run([*args, "--confidence", tmp_path / "conf"]) == 0  # the tree has no right views
    assert "with gated" in capsys.readouterr().out
    assert run(["fill", tree, tmp_path / "background", "--method", "background"]) == 0
    for frame in FRAMES:
        gated = read_disparity(disparity(tmp_path / "gated", frame))
        np.testing.assert_array_equal(
            gated, read_disparity(disparity(tmp_path / "background", frame))
        )
        assert np.all(read_disparity(disparity(tmp_path / "conf", frame)) == 65535)  # b = 0
    code = run(["fill", tree, tmp_path / "n", "--method", "nearest", "--gated"])
    assert code == 2 and "--gated gates the guided filler" in capsys.readouterr().err


def test_classical_method_fills_and_gives_a_confidence_from_the_table(
    tree, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # the table is read where calibrate_confidence writes it
    source = disparity(tree, FRAMES[0])
    out = tmp_path / "nearest.png"
    assert run(["fill", source, out, "--method", "nearest"]) == 0
    measured, filled = read_disparity(source), read_disparity(out)
    assert (filled > 0).all() and np.array_equal(filled[measured > 0], measured[measured > 0])
    conf = tmp_path / "conf.png"
    assert run(["fill", source, tmp_path / "n2.png", "--method", "nearest", "--confidence", conf])
    assert "expected-error table calibrate_confidence writes" in capsys.readouterr().err
    assert not conf.exists() and not (tmp_path / "n2.png").exists()
    table = {"two_sided": [[1.0]], "one_sided": [[2.0]], "remeasured": None, "nearby_surface": None}
    table["hidden_mae"] = 0.5  # a map without its left view: the level stays 1
    (tmp_path / "models").mkdir()
    (tmp_path / "models/confidence.json").write_text(
        json.dumps(
            {
                "version": TABLE_VERSION,
                "distance_edges": [],
                "gap_edges": [],
                "spread_edges": [],
                "fills": {"nearest": table},
            }
        )
    )
    assert (
        run(["fill", source, tmp_path / "n2.png", "--method", "nearest", "--confidence", conf]) == 0
    )
    confidence = read_disparity(conf)
    assert np.all(confidence[measured > 0] == 65535)
    assert set(np.unique(confidence[measured == 0])) <= {round(65535 / 2), round(65535 / 3)}
    assert "confidence level 1 (as calibrated): no left view" in capsys.readouterr().out


def test_a_trees_confidence_is_stated_at_its_level(tree, tmp_path, capsys):
    """--confidence measures the tree's level on its own frames (with their left views, even
    for a fill of the map alone) and states the table's errors times it; --confidence-level
    gives it instead."""
    from depthloop.fill.level import hidden_mae

    frames = []
    for frame in FRAMES:
        codes = read_disparity(disparity(tree, frame))
        rgb = read_rgb(frame_path(tree, "leftImg8bit", frame))
        frames.append((*decode_disparity(codes), rgb, None))
    mae = hidden_mae("background", frames)[0]  # the level's frames: both, in the tree's order
    table = tiny_confidence_table(tmp_path / "t.json", 1.0, hidden_mae_px=mae / 2)
    args = ["fill", tree, "--method", "background", "--confidence-table", table]
    stated = {}
    for name, extra in (("auto", []), ("given", ["--confidence-level", "2"])):
        out, conf = tmp_path / f"f_{name}", tmp_path / f"c_{name}"
        assert run([*args[:2], out, *args[2:], "--confidence", conf, *extra]) == 0
        summary = capsys.readouterr().out
        if name == "auto":  # measured on both frames: twice the table's hidden MAE
            assert "confidence level 2: the background fill errs" in summary
            assert "of 2 frame(s) hidden like their holes" in summary
        stated[name] = [
            scale_from_confidence(decode_confidence(read_disparity(disparity(conf, frame))))
            for frame in FRAMES
        ]
        holes = [read_disparity(disparity(tree, frame)) == 0 for frame in FRAMES]
        for b, hole in zip(stated[name], holes, strict=True):
            np.testing.assert_allclose(b[hole], 2.0, rtol=1e-3)  # the table's 1 px, times 2
            assert np.all(b[~hole] == 0)
    assert "confidence level 2 (given)" in summary
    assert run([*args[:2], tmp_path / "bad", *args[2:], "--confidence-level", "0"]) == 2
    assert "must be a positive number" in capsys.readouterr().err


def test_model_runs_the_kind_its_checkpoint_holds(tree, models, tmp_path, capsys):
    guided = tiny_guided_checkpoint(tmp_path / "g.pt")
    source, rgb = disparity(tree, FRAMES[0]), frame_path(tree, "leftImg8bit", FRAMES[0])
    assert run(["fill", source, tmp_path / "a.png", "--model", guided, "--rgb", rgb]) == 0
    assert "with guided" in capsys.readouterr().out
    assert run(["fill", source, tmp_path / "b.png", "--model", models["completion"]]) == 0
    assert "with completion" in capsys.readouterr().out
    code = run(
        ["fill", source, tmp_path / "c.png", "--method", "guided", "--model", models["loop"]]
    )
    assert code == 2 and "expected 'guided_filler'" in capsys.readouterr().err


def test_a_missing_guided_checkpoint_says_how_to_get_one(tree, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert run(["fill", tree, tmp_path / "filled", "--method", "guided"]) == 2
    err = capsys.readouterr().err
    assert "experiments/guided/models/gt.pt: missing" in err
    assert "run dvc repro experiments/guided/dvc.yaml" in err  # the learned pipeline, opt in


def test_default_checkpoints_follow_params(tree, tmp_path, monkeypatch, capsys):
    from depthloop.command.fill import default_checkpoint

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["guided"]["default"] = "self"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(tmp_path)
    final = params["loop"]["final"]
    assert default_checkpoint("loop")[0] == Path(f"models/unet_{final}.pt")
    assert run(["fill", tree, tmp_path / "filled", "--method", "guided"]) == 2
    err = capsys.readouterr().err
    assert "experiments/guided/models/self.pt: missing" in err and "guided.default self" in err


def test_shards_split_a_tree_into_disjoint_parts_that_make_up_the_whole(tree, tmp_path):
    guided = tiny_guided_checkpoint(tmp_path / "g.pt")
    # with a hidden MAE the confidence is stated at the tree's level: the whole tree's, in
    # every shard
    table = tiny_confidence_table(tmp_path / "table.json", hidden_mae_px=1.0)
    options = ["--model", guided, "--confidence-table", table, "--confidence"]
    assert run(["fill", tree, tmp_path / "all", *options, tmp_path / "all_conf"]) == 0
    parts: dict[str, bytes] = {}
    confidences: dict[str, bytes] = {}
    for index in range(2):
        out = tmp_path / f"shard_{index}"
        argv = ["fill", tree, out, *options, tmp_path / f"conf_{index}", "--shard", f"{index}/2"]
        assert run(argv) == 0
        files = tree_files(out)
        assert len(files) == 1 and not set(files) & set(parts)  # one of the two frames each
        parts |= files
        confidences |= tree_files(tmp_path / f"conf_{index}")
    assert parts == tree_files(tmp_path / "all")
    assert confidences == tree_files(tmp_path / "all_conf")


@pytest.mark.parametrize("shard", ["2/2", "1", "a/2", "-1/2", "0/0"])
def test_a_bad_shard_is_refused_before_any_output(tree, tmp_path, capsys, shard):
    assert run(["fill", tree, tmp_path / "out", "--shard", shard]) == 2
    assert "--shard" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_shard_and_cluster_are_for_trees(tree, tmp_path, capsys):
    source = disparity(tree, FRAMES[0])
    for flag, value in (("--shard", "0/2"), ("--cluster", "tcp://127.0.0.1:1")):
        assert run(["fill", source, tmp_path / "one.png", "--method", "nearest", flag, value]) == 2
        assert f"{flag} splits a tree; INPUT is one file" in capsys.readouterr().err
    assert not (tmp_path / "one.png").exists()


def test_onnxruntime_and_torch_fill_a_tree_within_one_code(tree, tmp_path):
    guided = tiny_guided_checkpoint(tmp_path / "g.pt")
    fills = {}
    for runtime in ("torch", "onnxruntime"):
        assert run(["fill", tree, tmp_path / runtime, "--model", guided, "--runtime", runtime]) == 0
        fills[runtime] = tree_files(tmp_path / runtime)
    for name, png in fills["torch"].items():
        a = read_disparity_bytes(png)
        b = read_disparity_bytes(fills["onnxruntime"][name])
        assert int(np.abs(a.astype(int) - b.astype(int)).max()) <= 1  # the 1/256 px step


def read_disparity_bytes(png: bytes) -> np.ndarray:
    import cv2

    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert decoded is not None, "a PNG the command wrote decodes"
    return decoded


def test_a_right_view_of_another_size_is_named_and_nothing_is_written(tree, tmp_path, capsys):
    with_right_views(tree)
    right = frame_path(tree, "rightImg8bit", FRAMES[1])
    write_png(right, read_rgb(right)[:, :-2])
    assert run(["fill", tree, tmp_path / "filled"]) == 2
    err = capsys.readouterr().err
    assert str(disparity(tree, FRAMES[1])) in err and str(right) in err
    assert f"size {NATIVE_W}x{NATIVE_H} does not match its RGB image" in err
    assert not (tmp_path / "filled").exists()


def test_default_of_one_file_without_right_is_the_background_fill(tree, tmp_path, capsys):
    frame = FRAMES[0]
    out = tmp_path / "one.png"
    assert run(["fill", disparity(tree, frame), out]) == 0
    out_text = capsys.readouterr().out
    assert "with background into" in out_text
    assert "(no --right: the default, stereo_background, reads the right views)" in out_text
    measured = read_disparity(disparity(tree, frame))
    expected = encode_disparity(fill_background(*decode_disparity(measured)))
    np.testing.assert_array_equal(read_disparity(out), expected)
