"""The Markdown report prints the metrics files' numbers, beside the paper's."""

from __future__ import annotations

import json

import pytest

from depthloop.errors import DepthloopError
from depthloop.evaluation.report import report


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
