"""The benchmarks of tools/ run end to end on tiny inputs, from the repository root."""

from __future__ import annotations

import json
import sys

from tests.helpers import ROOT


def run_tool(main, argv: list, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # the tools read params.yaml and stages/ from the repository root
    monkeypatch.setattr(sys, "argv", ["tool", *map(str, argv)])
    main()


def test_speed_times_every_row_at_a_tiny_size(tmp_path, monkeypatch, capsys):
    from tools import speed

    out = tmp_path / "bench.json"
    argv = [
        "--runs",
        "1",
        "--size",
        "32",
        "16",
        "--native-frames",
        "2",
        "--native-size",
        "64",
        "32",
    ]
    run_tool(speed.main, [*argv, "--out", out], monkeypatch)
    report = json.loads(out.read_text())
    assert report["setup"].startswith("32x16,") and report["runs"] == 1
    rows = {(row["method"], row["backend"]) for row in report["rows"]}
    assert (speed.NEAREST_ROW, "scipy") in rows and any(n.startswith("guided") for n, _ in rows)
    for key in ("guided_ms", "completion_ms", "predict_fill_ms", "nearest_ms"):
        assert report[key] > 0, key
    assert "guided filler" in capsys.readouterr().out


def test_native_rows_time_depthloop_fill_on_a_tree(tmp_path, monkeypatch):
    from tools import native, speed

    monkeypatch.chdir(ROOT)
    rows = native.native_rows({"nearest": ["--method", "nearest"]}, frames=2, size=(64, 32))
    assert rows["nearest_native_peak_rss_mb"] > 0 and "nearest_native_s_per_frame" in rows
    checkpoint = speed.save_random_guided(tmp_path / "guided.pt")
    pieces = native.guided_pieces(checkpoint, size=(64, 32), runs=1)
    assert pieces["network_1/1"] > 0 and pieces["mixture_at_holes"] > 0


def test_speed_reads_the_target_scale_from_params(monkeypatch):
    from depthloop.params import load_params
    from tools import speed

    monkeypatch.chdir(ROOT)
    args = {"in_channels": 2, "base_width": 4, "depth": 1, "separable": False}
    loaded = speed.random_model("completion", args, size=(32, 16))
    assert loaded.target_scale == load_params().train.target_scale
    assert loaded.input_size == (32, 16)


def test_scale_small_files_runs_dvc_on_a_tiny_folder(tmp_path, monkeypatch, capsys):
    from tools import scale

    run_tool(scale.main, ["small-files", "--frames", "2", "--work", tmp_path], monkeypatch)
    result = json.loads(capsys.readouterr().out)
    assert result["files"] == 2 and result["status_clean"] and result["status_saw_change"]
    assert result["status_clean_after_commit"]
