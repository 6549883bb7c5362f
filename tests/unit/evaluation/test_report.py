"""The Markdown report prints the metrics files' numbers, beside the paper's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depthloop.errors import DepthloopError
from depthloop.evaluation.report import headline_table, report


def test_report_tables(tmp_path):
    write = lambda name, data: (tmp_path / name).write_text(json.dumps(data))  # noqa: E731
    write(
        "prepare.json",
        {"frames": {"train": 4, "test": 2}, "invalid_fraction": 0.5, "invalid_pixels_mean": 10.0},
    )
    for k, accuracy in ((1, 40.0), (2, 61.25)):
        write(f"iter_{k}.json", {"k": k, "accuracy": accuracy, "corrected_pixels": 80.0})
    write(
        "completion.json",
        {
            "accuracy": 70.0,
            "measured_accuracy": 75.0,
            "corrected_pixels": 99.0,
            "ms_per_frame": 3.5,
            "predict_fill_ms_per_frame": 7.0,
        },
    )
    nearest = {"kind": "classical", "hole_mae_px": 0.5, "hidden_mae_px": 0.25}
    write("evaluate.json", {"frames": 2, "nearest": nearest})
    text = report(tmp_path)
    assert "4 train / 2 test frames, 50.0 % invalid" in text
    assert "| 2 | 61.25 | 88.16 | 80.00 | 65.80 |" in text  # ours beside the paper's Table 2
    assert "| nearest | classical | 0.50 | - | - | - | 0.25 |" in text
    assert "shifted camera" not in text
    guided = {"kind": "learned", "hole_mae_px": 0.4, "hidden_mae_px": 0.3, "ause_px": 0.05}
    write("evaluate_shifted.json", {"frames": 2, "guided_gt": guided})
    assert "| guided_gt | learned | 0.40 | - | - | - | 0.30 | - | - | 0.05 |" in report(tmp_path)
    (tmp_path / "evaluate.json").unlink()
    with pytest.raises(DepthloopError, match="evaluate.json: missing"):
        report(tmp_path)


def test_headline_sorts_by_the_real_frames_and_reads_every_test_set(tmp_path):
    rows = {
        "evaluate_real.json": {"a": 3.0, "b": 2.0},
        "evaluate.json": {"a": 0.5, "b": 0.75},
        "evaluate_shifted.json": {"a": 1.0},
    }
    for name, maes in rows.items():
        table = {m: {"kind": "classical", "hole_mae_px": v} for m, v in maes.items()}
        (tmp_path / name).write_text(json.dumps({"frames": 2} | table))
    lines = headline_table(tmp_path).splitlines()
    assert lines[2:] == [
        "| b | classical | 2.00 | 0.75 | - |",
        "| a | classical | 3.00 | 0.50 | 1.00 |",
    ]


def test_readme_headline_is_the_committed_metrics():
    """The README's front-page table is headline_table of the committed metrics/, verbatim."""
    root = Path(__file__).resolve().parents[3]
    assert headline_table(root / "metrics") in (root / "README.md").read_text()


def test_results_page_holds_the_report_of_the_committed_metrics():
    """docs/results.md carries python -m depthloop.evaluation.report's output, verbatim."""
    root = Path(__file__).resolve().parents[3]
    assert report(root / "metrics") in (root / "docs" / "results.md").read_text()


def test_group_table_has_a_column_per_matcher_and_the_pooled_one():
    from depthloop.evaluation.report import group_table

    row = lambda mae: {"kind": "classical", "hole_mae_px": mae}  # noqa: E731
    real = {
        "frames": 4,
        "background": row(3.0),
        "stereo_background": row(2.0),
        "groups": {"sgbm": {"background": row(2.5), "stereo_background": row(1.5)},
                   "bm15": {"background": row(3.5)}},
    }  # fmt: skip
    text = group_table(real, "hole_mae_px")
    assert text.splitlines()[0] == "| method | sgbm | bm15 | pooled |"
    assert "| stereo_background | 1.50 | - | 2.00 |" in text  # best pooled first
    assert text.index("stereo_background") < text.index("| background")
