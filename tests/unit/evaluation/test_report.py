"""The Markdown report prints the metrics files' numbers, beside the paper's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depthloop.errors import DepthloopError
from depthloop.evaluation.report import (
    CHOICE_BEGIN,
    CHOICE_END,
    LEARNED_METRICS,
    RESULTS_PAGE,
    SPEED_PAGE,
    TIMES_BEGIN,
    TIMES_END,
    choice_table,
    readme_with_block,
    readme_with_choice,
    report,
    speed_page,
    times_text,
)
from tests.helpers import ROOT
from tools.fresh_clone import readme_commands

README_TEXT = (ROOT / "README.md").read_text()


def _row(kind: str, mae: float, **more) -> dict:
    return {"kind": kind, "hole_mae_px": mae, "hidden_mae_px": mae / 2, "ms_per_frame": 1.0} | more


def write_metrics(root: Path, learned: bool = False) -> Path:
    """A tiny committed metrics/ (and experiments/guided/metrics/ with ``learned``)."""
    metrics = root / "metrics"
    (metrics / "scores").mkdir(parents=True)
    write = lambda path, data: path.write_text(json.dumps(data))  # noqa: E731
    write(
        metrics / "prepare.json",
        {"frames": {"train": 4, "test": 2}, "invalid_fraction": 0.5, "invalid_pixels_mean": 10.0},
    )
    for k, accuracy in ((1, 40.0), (2, 61.25)):
        row = {"k": k, "accuracy": accuracy, "corrected_pixels": 80.0, "hole_mae_px": 3.0 - k}
        write(metrics / "scores" / f"iter_{k}.json", row)
    completion = {"accuracy": 70.0, "measured_accuracy": 75.0, "corrected_pixels": 99.0}
    completion |= {"ms_per_frame": 3.5, "predict_fill_ms_per_frame": 7.0}
    write(metrics / "scores" / "completion.json", completion)
    default = {
        "stereo_background": _row("classical", 2.0),
        "background": _row("classical", 3.0),
        "nearest": _row("classical", 2.5),
        "completion": _row("paper", 5.0),
    }
    for name in ("evaluate.json", "evaluate_shifted.json", "evaluate_real.json"):
        write(metrics / name, {"frames": 2} | default)
    if learned:
        guided = root / "experiments" / "metrics"
        guided.mkdir(parents=True)
        for name, mae in (("evaluate.json", 1.0), ("evaluate_shifted.json", 1.5)):
            write(guided / name, {"frames": 2, "guided_gt": _row("learned", mae)})
        write(guided / "evaluate_real.json", {"frames": 2, "guided_gt": _row("learned", 4.0)})
    return metrics


def test_report_prints_table_2_beside_the_paper_and_every_set(tmp_path):
    metrics = write_metrics(tmp_path)
    text = report(metrics)
    assert "4 train / 2 test frames, 50.0 % invalid" in text
    assert "| 2 | 61.25 | 88.16 | 80.00 | 65.80 |" in text  # ours beside the paper's Table 2
    assert "from 40.00 % at k = 1 to 61.25 % at k = 2 (the paper: 82.78 to 90.19)" in text
    assert "| stereo_background | classical | 2.00 | - | - | - | 1.00 |" in text
    assert "Its pipeline has not run here" in text
    (metrics / "evaluate.json").unlink()
    with pytest.raises(DepthloopError, match="evaluate.json: missing"):
        report(metrics)


def test_report_puts_the_learned_rows_beside_the_default(tmp_path):
    metrics = write_metrics(tmp_path, learned=True)
    text = report(metrics, tmp_path / "experiments" / "metrics")
    assert "| guided_gt | learned | 1.00 |" in text  # the test split's table
    ratios = "2.00x on the real frames, 0.50x on the embedded test split"
    assert f"- `guided_gt`, its hole MAE over the default's: {ratios}" in text


def test_choice_table_holds_the_defaults_and_the_best_of_each_kind(tmp_path):
    metrics = write_metrics(tmp_path, learned=True)
    lines = choice_table(metrics, tmp_path / "experiments" / "metrics").splitlines()
    names = [line.split(" | ")[0].strip("| `") for line in lines[2:]]
    assert names == ["stereo_background", "background", "completion", "guided_gt"]
    assert "nearest" not in names  # neither a default nor the best of its kind anywhere
    assert lines[2].endswith("| 2.00 | 2.00 | 2.00 | 1.00 |")


def test_readme_block_is_replaced_and_a_readme_without_it_refused():
    readme = f"top\n{CHOICE_BEGIN}\nold\n{CHOICE_END}\nbottom\n"
    assert readme_with_choice(readme, "new") == f"top\n{CHOICE_BEGIN}\nnew\n{CHOICE_END}\nbottom\n"
    with pytest.raises(DepthloopError, match="which-fill"):
        readme_with_choice("no block", "new")


def test_readme_table_is_the_committed_metrics():
    """The README's table of which fill to use is choice_table of the committed metrics."""
    table = choice_table(ROOT / "metrics", ROOT / LEARNED_METRICS)
    assert readme_with_choice(README_TEXT, table) == README_TEXT


def test_readme_times_are_the_committed_fresh_clone_run():
    """The README's times are times_text of metrics/fresh_clone.json, and its steps are the
    README's own two commands."""
    times = json.loads((ROOT / "metrics" / "fresh_clone.json").read_text())
    assert readme_with_block(README_TEXT, TIMES_BEGIN, TIMES_END, times_text(ROOT / "metrics")) == (
        README_TEXT
    )
    first, second = readme_commands(ROOT / "README.md")
    assert [row["step"] for row in times["first_command"]] == first
    assert [row["step"] for row in times.get("second_command", [])] in ([], second)


def test_speed_page_is_the_committed_bench():
    """docs/speed.md is speed_page of metrics/bench.json, verbatim."""
    bench = json.loads((ROOT / "metrics" / "bench.json").read_text())
    assert (ROOT / SPEED_PAGE).read_text() == speed_page(bench)


def test_speed_page_lists_every_native_method_of_the_bench():
    bench = {
        "rows": [],
        "io_floor_native_s_per_frame": 0.1,
        "stereo_background_native_s_per_frame": 0.2,
    }
    bench |= {"stereo_background_native_floor_ratio": 2.0}
    page = speed_page(bench)
    assert "| `stereo_background` | 0.20 | 2.00 | - | - |" in page
    assert "| `io_floor` | 0.10 |" in page


def test_results_page_is_the_report_of_the_committed_metrics():
    """docs/results.md is python -m depthloop.evaluation.report's output, verbatim."""
    page = report(ROOT / "metrics", ROOT / LEARNED_METRICS)
    assert (ROOT / RESULTS_PAGE).read_text() == page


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
