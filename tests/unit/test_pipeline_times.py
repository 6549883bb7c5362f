"""tools.pipeline_times reads stage times off dvc repro's output."""

from __future__ import annotations

from tools.pipeline_times import format_table, stage_times


def test_each_stage_runs_until_the_next_starts_and_skipped_ones_take_none():
    lines = [
        (0.5, "Stage 'synthesize' didn't change, skipping"),
        (1.0, "Running stage 'prepare':"),
        (1.1, "> python -m stages.prepare"),
        (4.0, "Running stage 'train@1':"),
        (9.5, "Updating lock file 'dvc.lock'"),
    ]
    times, skipped = stage_times(lines, end=10.0)
    assert times == {"prepare": 3.0, "train@1": 6.0}
    assert skipped == ["synthesize"]
    table = format_table(times, skipped, 10.0)
    assert table.index("train@1") < table.index("prepare")  # the slowest first
    assert "skipped (unchanged): synthesize" in table
