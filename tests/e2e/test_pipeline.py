"""End to end: the real ``dvc repro`` on a shrunk configuration, in a copy of the project."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import run

# one worker runs every test of the shared repro (conftest.py), test_remote.py's too
pytestmark = pytest.mark.xdist_group("reproduced")


@pytest.fixture
def repro(reproduced) -> Path:
    """The shrunk project after one ``dvc repro`` (conftest.py), shared with test_remote."""
    return reproduced


def test_repro_writes_every_generation_and_table(repro):
    for k in (0, 1, 2):
        assert any((repro / f"data/gen_{k}/disparity/test").rglob("*_disparity.png"))
    shown = json.loads(run(["dvc", "metrics", "show", "--json"], repro).stdout)
    files = next(iter(shown.values()))["data"]
    rows = {path: entry["data"] for path, entry in files.items()}
    assert set(rows) >= {
        "metrics/iter_1.json",
        "metrics/iter_2.json",
        "metrics/prepare.json",
        "metrics/completion.json",
    }
    for k in (1, 2):
        row = rows[f"metrics/iter_{k}.json"]
        assert row["k"] == k and row["frames"] == 3
        assert 0.0 <= row["corrected_pixels"] <= 100.0
        assert row["hole_mae_px"] > 0.0
    assert rows["metrics/completion.json"]["ms_per_frame"] > 0.0
    methods = {"nearest", "background", "weighted_median", "loop_final", "completion"}
    methods |= {"guided_gt", "guided_self", "gated_gt", "gated_self"}  # gated: by the table
    for name in ("metrics/evaluate.json", "metrics/evaluate_shifted.json"):
        assert methods <= set(rows[name]), name
        assert all(rows[name][m]["hole_mae_px"] >= 0.0 for m in methods), name
        assert rows[name]["guided_gt"]["kind"] == "learned"
    assert "accuracy" not in rows["metrics/evaluate_shifted.json"]["completion"]
    real = rows["metrics/evaluate_real.json"]
    assert methods <= set(real) and real["frames"] == 6  # 2 pairs, 3 matchers
    assert all(0 < real[m]["band_pct_of_holes"] < 100 for m in methods)
    assert real["guided_gt"]["expected_error_px"] > 0
    cities = ["middlebury", "middlebury_bm15", "middlebury_sgbm_hh9"]  # one per matcher
    assert list(real["groups"]) == cities
    assert all(
        real["groups"][c]["frames"] == 2 and methods <= set(real["groups"][c]) for c in cities
    )
    panels = sorted(p.name for p in (repro / "metrics/panels/evaluate_real").glob("*.png"))
    assert panels == sorted(f"{c}_00000{i}_000019.png" for c in cities for i in (0, 1))
    assert (repro / "models/guided/self.pt").is_file()
    for name in ("metrics/evaluate_shifted.json", "metrics/evaluate_real.json"):
        assert rows[name]["guided_adapted"]["kind"] == "learned", name  # adapt@shifted, @real
        assert rows[name]["gated_adapted"]["expected_error_px"] > 0, name
        assert -1.0 <= rows[name]["protocol"]["kinds_spearman_hidden_vs_hole_mae"] <= 1.0, name
    assert (repro / "models/adapted/real.pt").is_file()
    assert (repro / "metrics/train/iter_2.tsv").read_text().startswith("epoch\t")
    assert (repro / "metrics/figure11.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_second_repro_runs_nothing(repro):
    status = run(["dvc", "status"], repro).stdout
    assert "up to date" in status, status
    assert "Running stage" not in run(["dvc", "repro"], repro).stdout
