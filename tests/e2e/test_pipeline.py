"""End to end: the real ``dvc repro`` on a shrunk configuration, in a copy of the project:
the default pipeline, what ``dvc metrics show`` and ``dvc plots show`` give of it, and the
learned family's own pipeline after it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depthloop.pipeline.scoring import COMPLETION_TIMING, TABLE_FIELDS
from tests.helpers import LEARNED_PIPELINE, run

# one worker runs every test of the shared repro (conftest.py), test_remote.py's too
pytestmark = pytest.mark.xdist_group("reproduced")

SCREEN_COLUMNS = 160  # plain `dvc metrics show` must fit this wide
DEFAULT_METHODS = {"nearest", "background", "stereo_background", "loop_final", "completion"}
LEARNED_METHODS = {"guided_gt", "guided_self", "gated_gt", "gated_self"}
SETS = ("evaluate", "evaluate_shifted", "evaluate_real")


@pytest.fixture
def repro(reproduced) -> Path:
    """The shrunk project after one ``dvc repro`` (conftest.py), shared with test_remote."""
    return reproduced


def test_plain_metrics_show_prints_table_2_readably(repro):
    lines = run(["dvc", "metrics", "show"], repro).stdout.splitlines()
    assert max(len(line) for line in lines) <= SCREEN_COLUMNS, "\n".join(lines)
    paths = [line.split()[0] for line in lines[1:]]
    assert paths == ["metrics/iter_1.json", "metrics/iter_2.json", "metrics/completion.json"]
    assert sorted(lines[0].split()) == sorted(["Path", *TABLE_FIELDS, *COMPLETION_TIMING])
    shown = json.loads(run(["dvc", "metrics", "show", "--json"], repro).stdout)
    rows = {path: entry["data"] for path, entry in next(iter(shown.values()))["data"].items()}
    for k in (1, 2):
        row = rows[f"metrics/iter_{k}.json"]
        assert list(row) == list(TABLE_FIELDS)
        assert 0.0 <= row["corrected_pixels"] <= 100.0 and row["hole_mae_px"] > 0.0
        scores = json.loads((repro / f"metrics/scores/iter_{k}.json").read_text())
        assert scores["k"] == k and scores["frames"] == 3
        assert all(scores[field] == row[field] for field in TABLE_FIELDS)  # the same numbers
    completion = rows["metrics/completion.json"]
    assert completion["ms_per_frame"] > 0.0 and completion["predict_fill_ms"] > 0.0


def test_every_set_is_one_command_away(repro):
    for name in SETS:
        lines = run(["dvc", "metrics", "show", f"metrics/{name}.json"], repro).stdout.splitlines()
        assert lines[1].startswith(f"metrics/{name}.json"), name
        scores = json.loads((repro / f"metrics/{name}.json").read_text())
        assert DEFAULT_METHODS <= set(scores), name
        assert not LEARNED_METHODS & set(scores), name  # the learned rows are their own
        bars = (repro / f"metrics/hole_mae/{name}.csv").read_text().splitlines()
        assert bars[0] == "method,kind,hole_mae_px" and len(bars) > len(DEFAULT_METHODS)
    assert (
        "accuracy"
        not in json.loads((repro / "metrics/evaluate_shifted.json").read_text())["completion"]
    )
    real = json.loads((repro / "metrics/evaluate_real.json").read_text())
    assert real["frames"] == 6  # 2 pairs, 3 matchers
    cities = ["middlebury", "middlebury_bm15", "middlebury_sgbm_hh9"]  # one per matcher
    assert list(real["groups"]) == cities
    plots = json.loads(run(["dvc", "plots", "show", "--json"], repro).stdout)["data"]
    for name in SETS:
        assert f"metrics/hole_mae/{name}.csv" in plots, sorted(plots)
    assert (repro / "metrics/train/iter_2.tsv").read_text().startswith("epoch\t")
    assert (repro / "metrics/figure11.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert not (repro / "experiments/guided/models").exists()  # the learned family: opt in


def test_second_repro_runs_nothing(repro):
    # the default pipeline's status: plain `dvc status` lists the learned one's stages too
    status = run(["dvc", "status", "dvc.yaml"], repro).stdout
    assert "up to date" in status, status
    assert "Running stage" not in run(["dvc", "repro"], repro).stdout


def test_the_learned_pipeline_scores_its_rows_and_fills_with_its_checkpoint(reproduced_copy):
    project = reproduced_copy
    out = run(["dvc", "repro", LEARNED_PIPELINE], project).stdout
    stage = f"Running stage '{LEARNED_PIPELINE}:train_guided@gt'"  # DVC names it by its file
    assert stage in out and "Running stage 'prepare'" not in out
    for name in SETS:
        scores = json.loads((project / f"experiments/guided/metrics/{name}.json").read_text())
        assert set(scores) >= LEARNED_METHODS, name
        assert all(scores[m]["kind"] == "learned" for m in LEARNED_METHODS), name
        assert scores["guided_gt"]["expected_error_px"] > 0, name
    assert "up to date" in run(["dvc", "status", LEARNED_PIPELINE], project).stdout
    filled = run(["depthloop", "fill", "data/real", "filled", "--method", "guided"], project)
    assert "with guided into filled" in filled.stdout, filled.stdout


def test_metrics_diff_shows_what_moved_between_two_commits(reproduced_copy):
    project = reproduced_copy
    run(["git", "config", "user.email", "ci@depthloop.invalid"], project)
    run(["git", "config", "user.name", "depthloop CI"], project)
    run(["git", "add", "-A"], project)  # this test's own repository: everything is meant
    run(["git", "commit", "-q", "-m", "shrunk pipeline"], project)
    row = json.loads((project / "metrics/iter_2.json").read_text())
    row["accuracy"] += 1.5
    (project / "metrics/iter_2.json").write_text(json.dumps(row))
    lines = run(["dvc", "metrics", "diff"], project).stdout.splitlines()
    moved = [line.split() for line in lines if line.startswith("metrics/iter_2.json")]
    assert [cells[1] for cells in moved] == ["accuracy"]  # only what moved
    assert float(moved[0][-1]) == pytest.approx(1.5, abs=1e-3)
