"""The benchmarks of tools/ run end to end on tiny inputs, from the repository root."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from tests.helpers import ROOT


def run_tool(main, argv: list, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # the tools read params.yaml and stages/ from the repository root
    monkeypatch.setattr(sys, "argv", ["tool", *map(str, argv)])
    main()


def test_speed_times_every_row_at_a_tiny_size(tmp_path, monkeypatch, capsys):
    from tools import network_speed, png_levels, speed

    out = tmp_path / "bench.json"
    argv = [
        "--runs",
        "1",
        "--size",
        "32",
        "16",
        "--native-frames",
        "2",
        "--native-rounds",
        "1",
        "--native-size",
        "64",
        "32",
        "--png-frames",
        "1",
        "--png-runs",
        "1",
    ]
    run_tool(speed.main, [*argv, "--out", out], monkeypatch)
    report = json.loads(out.read_text())
    assert report["setup"].startswith("32x16,") and report["runs"] == 1
    rows = {(row["method"], row["backend"]) for row in report["rows"]}
    assert (network_speed.NEAREST_ROW, "scipy") in rows
    assert any(name.startswith("guided") for name, _ in rows)
    for key in ("guided_ms", "completion_ms", "predict_fill_ms", "nearest_ms"):
        assert report[key] > 0, key
    floor = report["io_floor_native_s_per_frame"]
    assert floor > 0 and report["io_floor_left_only_native_s_per_frame"] > 0
    for method in ("stereo_background", "guided", "guided_left_only", "nearest", "background"):
        ratio = report[f"{method}_native_floor_ratio"]
        assert ratio == report[f"{method}_native_s_per_frame"] / floor, method
    assert "io_floor_native_floor_ratio" not in report
    own = report["io_floor_disparity_only_native_s_per_frame"]
    assert report["nearest_native_own_floor_ratio"] == report["nearest_native_s_per_frame"] / own
    assert report["guided_native_own_floor_ratio"] == report["guided_native_floor_ratio"]
    assert [row["setting"] for row in report["png_levels"]] == list(png_levels.SETTINGS)
    assert "guided filler" in capsys.readouterr().out


def test_io_floor_writes_each_map_back_through_the_command_io(tmp_path, monkeypatch):
    from depthloop.io.cityscapes import read_disparity
    from tools import native

    monkeypatch.chdir(ROOT)
    tree = tmp_path / "tree"
    native.write_tree(tree, native.source_frames(2, tmp_path, tmp_path), (64, 32))
    native.copy_through_command_io(tree, tmp_path / "out")
    maps = sorted((tree / "disparity").rglob("*.png"))
    assert len(maps) == 2
    for path in maps:
        copy = tmp_path / "out" / path.relative_to(tree)
        assert (read_disparity(copy) == read_disparity(path)).all()
    native.copy_through_command_io(tree, tmp_path / "maps_only", rgb=False)
    assert sorted((tmp_path / "maps_only").rglob("*.png")) == sorted(
        tmp_path / "maps_only" / path.relative_to(tree) for path in maps
    )
    floors = {"all": [native.IO_FLOOR], "maps": [native.IO_FLOOR, native.DISPARITY_ONLY]}
    rows = native.native_rows(floors, frames=2, size=(64, 32))
    assert rows["all_native_s_per_frame"] > 0 and rows["maps_native_peak_rss_mb"] > 0


def test_png_levels_time_each_setting_and_decode_to_the_same_codes():
    from tools import png_levels

    results = {r["setting"]: r for r in png_levels.png_levels(frames=1, size=(64, 32), runs=1)}
    assert set(results) == set(png_levels.SETTINGS)
    default = results[png_levels.DEFAULT]
    assert default["same_bytes_as_default"] and default["size_vs_default"] == 1.0
    # stored (level 0) holds every byte of the 64x32 uint16 map; level 9 compresses
    assert results["level 0"]["size_mb"] * 1e6 > 64 * 32 * 2 > results["level 9"]["size_mb"] * 1e6
    assert all(r["write_ms"] > 0 and r["decode_ms"] > 0 for r in results.values())


def test_png_levels_refuse_a_map_that_decodes_to_other_codes(tmp_path):
    from depthloop.io.cityscapes import write_png
    from tools import png_levels

    codes = np.arange(64 * 32, dtype=np.uint16).reshape(32, 64)
    write_png(tmp_path / "map.png", codes)
    png_levels.check_decodes(tmp_path / "map.png", codes)
    with pytest.raises(AssertionError, match="other codes"):
        png_levels.check_decodes(tmp_path / "map.png", codes + 1)


def test_native_rows_time_depthloop_fill_on_a_tree(tmp_path, monkeypatch):
    from tools import bench_networks, native

    monkeypatch.chdir(ROOT)
    rows = native.native_rows({"nearest": ["--method", "nearest"]}, frames=2, size=(64, 32))
    assert rows["nearest_native_peak_rss_mb"] > 0 and "nearest_native_s_per_frame" in rows
    checkpoint = bench_networks.save_random_guided(tmp_path / "guided.pt")
    pieces = native.guided_pieces(checkpoint, size=(64, 32), runs=1)
    assert pieces["network_1/1"] > 0 and pieces["mixture_at_holes"] > 0


def test_speed_reads_the_target_scale_from_params(monkeypatch):
    from depthloop.params import load_params
    from tools import bench_networks

    monkeypatch.chdir(ROOT)
    args = {"in_channels": 2, "base_width": 4, "depth": 1, "separable": False}
    loaded = bench_networks.random_model("completion", args, size=(32, 16))
    assert loaded.target_scale == load_params().train.target_scale
    assert loaded.input_size == (32, 16)


def test_scale_small_files_runs_dvc_on_a_tiny_folder(tmp_path, monkeypatch, capsys):
    from tools import scale

    run_tool(scale.main, ["small-files", "--frames", "2", "--work", tmp_path], monkeypatch)
    result = json.loads(capsys.readouterr().out)
    assert result["files"] == 2 and result["status_clean"] and result["status_saw_change"]
    assert result["status_clean_after_commit"]


def test_each_formats_floor_writes_its_maps_back_in_its_format(tmp_path, monkeypatch):
    from tools import native

    monkeypatch.chdir(ROOT)
    frames = native.source_frames(2, tmp_path, tmp_path)
    for name, (_, _, maps) in native.FORMAT_TREES.items():
        tree = tmp_path / name
        native.write_format_tree(tree, frames, (64, 32), name)
        native.copy_through_command_io(tree, tmp_path / f"out_{name}", maps=maps)
        written = sorted(tree.glob(f"{maps}/*.png" if name == "kitti" else f"*/{maps}"))
        assert len(written) == 2, name
        for path in written:
            copy = tmp_path / f"out_{name}" / path.relative_to(tree)
            assert copy.read_bytes() == path.read_bytes(), path  # the same encoder: bit-exact
