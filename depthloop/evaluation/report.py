"""Print the metrics files as the paper's Table 2 and the comparison tables, in Markdown.

``dvc metrics show`` lists every key of every file in one wide table; this prints the same
numbers in the shape of the paper's tables:
``python -m depthloop.evaluation.report [--metrics metrics]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from depthloop.errors import file_error, run_stage

PAPER_TABLE_2 = {
    1: (82.78, 58.3),
    2: (88.16, 65.8),
    3: (89.11, 70.5),
    4: (89.83, 72.5),
    5: (90.19, 73.3),
}
PAPER_COMPLETION_ACCURACY = 96.44
LOOP_COLUMNS = [
    ("accuracy", "accuracy (Eq. 3)"),
    ("corrected_pixels", "corrected px % (Eq. 4)"),
    ("measured_accuracy", "measured_accuracy"),
    ("hole_mae_px", "hole MAE px"),
    ("hole_bad1_pct", "hole bad-1px %"),
    ("hole_unfilled_pct", "unfilled %"),
    ("absrel", "AbsRel"),
    ("rmse_m", "RMSE m"),
    ("delta1", "delta1 %"),
]
METHOD_COLUMNS = [
    ("kind", "kind"),
    ("hole_mae_px", "hole MAE px"),
    ("hole_bad1_pct", "hole bad-1px %"),
    ("hole_absrel", "hole AbsRel"),
    ("hole_unfilled_pct", "unfilled %"),
    ("hidden_mae_px", "hidden MAE px"),
    ("hidden_bad1_pct", "hidden bad-1px %"),
    ("hole_mae_top50_px", "top-50 % MAE px"),
    ("ause_px", "AUSE px"),
    ("ms_per_frame", "ms/frame"),
]
# the real frames: the hole error by region, and how well a confidence ranks and states it
REAL_COLUMNS = [
    ("kind", "kind"),
    ("hole_mae_px", "hole MAE px"),
    ("band_hole_mae_px", "left band MAE px"),
    ("interior_hole_mae_px", "other holes MAE px"),
    ("hole_bad1_pct", "hole bad-1px %"),
    ("hole_mae_top50_px", "top-50 % MAE px"),
    ("ause_px", "AUSE px"),
    ("expected_over_mae", "mean b / MAE"),
    ("spearman_b_error", "Spearman b, error"),
    ("ms_per_frame", "ms/frame"),
]


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise file_error(path, "missing; run dvc repro (or dvc pull) first") from None
    except json.JSONDecodeError as error:
        raise file_error(path, f"not JSON ({error})") from None


def _cell(value) -> str:
    return "-" if value is None else f"{value:.2f}" if isinstance(value, float) else str(value)


def markdown(header: list[str], rows: list[list]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(value) for value in row) + " |" for row in rows]
    return "\n".join(lines)


def loop_table(metrics: Path) -> str:
    """Table 2 (one row per iteration) with the paper's numbers beside ours."""
    paths = sorted(metrics.glob("iter_*.json"), key=lambda p: int(p.stem.split("_")[1]))
    rows = []
    for path in paths:
        row = _read(path)
        paper = PAPER_TABLE_2.get(row["k"], (None, None))
        values = [row.get(key) for key, _ in LOOP_COLUMNS]
        rows.append([row["k"], values[0], paper[0], values[1], paper[1], *values[2:]])
    names = [name for _, name in LOOP_COLUMNS]
    header = ["k", names[0], "paper", names[1], "paper", *names[2:]]
    return markdown(header, rows)


def method_table(evaluate: dict, columns: list[tuple[str, str]] = METHOD_COLUMNS) -> str:
    """Every hole-filling method on the same test holes, best hole MAE first."""
    methods = [
        name
        for name, value in evaluate.items()
        if isinstance(value, dict) and "hidden_mae_px" in value
    ]
    methods.sort(key=lambda name: evaluate[name].get("hole_mae_px", float("inf")))
    rows = [[name, *[evaluate[name].get(key) for key, _ in columns]] for name in methods]
    return markdown(["method", *[name for _, name in columns]], rows)


HEADLINE_FILES = {  # the headline's columns: the hole MAE of each test set, real frames first
    "evaluate_real.json": "real frames",
    "evaluate.json": "embedded test split",
    "evaluate_shifted.json": "shifted camera",
}


def headline_table(metrics: Path) -> str:
    """Hole MAE (px) of every method on the real frames, the embedded test split and the
    shifted camera, best on the real frames first; the README's front-page table."""
    tables = {name: _read(metrics / name) for name in HEADLINE_FILES}
    first = tables["evaluate_real.json"]
    methods = [n for n, v in first.items() if isinstance(v, dict) and "hole_mae_px" in v]
    methods.sort(key=lambda name: first[name]["hole_mae_px"])
    rows = [
        [name, first[name]["kind"], *[t.get(name, {}).get("hole_mae_px") for t in tables.values()]]
        for name in methods
    ]
    header = ["method", "kind", *[f"{title} hole MAE px" for title in HEADLINE_FILES.values()]]
    return markdown(header, rows)


# the real frames' groups (one per matcher that measured them): these columns, group by group
GROUP_COLUMNS = [
    ("hole_mae_px", "hole MAE px"),
    ("interior_hole_mae_px", "other holes MAE px"),
    ("hole_mae_top50_px", "top-50 % MAE px"),
    ("expected_over_mae", "mean b / MAE"),
]


def group_table(real: dict, key: str) -> str:
    """Method rows, one column per group of the real frames and the pooled one: ``key``'s
    value, best pooled first (a method a group lacks reads '-')."""
    groups = real.get("groups", {})
    methods = [n for n, v in real.items() if isinstance(v, dict) and "hole_mae_px" in v]
    methods.sort(key=lambda name: real[name].get(key) or float("inf"))
    rows = [
        [name, *[groups[group].get(name, {}).get(key) for group in groups], real[name].get(key)]
        for name in methods
    ]
    return markdown(["method", *groups, "pooled"], rows)


# the hole MAE by kind of hole (``depthloop.stereo.holes.hole_kinds``, from the map and the
# left view alone): (MAE field, share field, title) of the band and of the holes outside it
KIND_COLUMNS = [
    ("band_hole_mae_px", "band_pct_of_holes", "left band"),
    ("by_kind_occlusion_hole_mae_px", "by_kind_occlusion_pct_of_holes", "occlusion-like"),
    ("by_kind_textureless_hole_mae_px", "by_kind_textureless_pct_of_holes", "textureless"),
    ("by_kind_other_hole_mae_px", "by_kind_other_pct_of_holes", "other kinds"),
]


def kinds_table(table: dict) -> str:
    """Hole MAE px of every method in each kind of hole, best hole MAE first; each column's
    header gives its share of the scored holes (the same holes for every method)."""
    methods = [n for n, v in table.items() if isinstance(v, dict) and "hole_mae_px" in v]
    methods.sort(key=lambda name: table[name]["hole_mae_px"])
    shares = table[methods[0]] if methods else {}
    header = ["method", "hole MAE px"] + [
        f"{title} ({shares[share]:.0f} % of holes)" if share in shares else title
        for _, share, title in KIND_COLUMNS
    ]
    rows = [
        [name, table[name]["hole_mae_px"], *[table[name].get(key) for key, _, _ in KIND_COLUMNS]]
        for name in methods
    ]
    return markdown(header, rows)


# the learned fill's pieces, each adding one thing to the row above it, against the default
ABLATION_ROWS = [
    ("guided_gt", "trained on our street renders with their ground truth"),
    ("guided_self", "the same, self-supervised (measured pixels hidden, no ground truth)"),
    ("guided_adapted", "guided_gt adapted to the scored tree's own maps and views"),
    ("gated_gt", "guided_gt, the default's value where its table expects less error"),
    ("gated_adapted", "guided_adapted, gated the same way"),
]
DEFAULT_ROW = "stereo_background"


def ablation_table(evaluate: dict, shifted: dict, real: dict) -> str:
    """Hole MAE px of each piece of the learned fill (``ABLATION_ROWS``) over the default's on
    every set: the test split, the shifted camera, the real frames pooled, each real group
    and the real frames' holes outside the band ('-': a set that does not score the row)."""

    def ratio(table: dict, name: str, key: str = "hole_mae_px") -> str:
        row, default = table.get(name, {}), table.get(DEFAULT_ROW, {})
        if key not in row or not default.get(key):
            return "-"
        return f"{row[key]:.2f} ({row[key] / default[key]:.2f}x)"

    groups = real.get("groups", {})
    header = ["method", "what it adds", "test split", "shifted camera", "real pooled"]
    header += [f"real {group}" for group in groups] + ["real other holes"]
    rows = [
        [name, what, ratio(evaluate, name), ratio(shifted, name), ratio(real, name)]
        + [ratio(groups[group], name) for group in groups]
        + [ratio(real, name, "interior_hole_mae_px")]
        for name, what in ABLATION_ROWS + [(DEFAULT_ROW, "the default, classical")]
    ]
    return markdown(header, rows)


def kinds_agreement(tables: dict[str, dict]) -> str:
    """One line: how the hidden measurements in each set's own kinds of hole (what ``adapt``
    trains on) rank the methods against the ground truth, and their error against the true."""
    protocols = {name: t.get("protocol", {}) for name, t in tables.items()}
    if not all("kinds_spearman_hidden_vs_hole_mae" in p for p in protocols.values()):
        return ""
    spearman = ", ".join(
        f"{p['kinds_spearman_hidden_vs_hole_mae']:.2f} ({name})" for name, p in protocols.items()
    )
    ratios = ", ".join(
        f"{p['kinds_median_hidden_over_hole_mae']:.2f}x ({name})" for name, p in protocols.items()
    )
    return (
        f"Measured pixels hidden in the tree's own kinds of hole vs ground truth: Spearman over "
        f"the methods {spearman}; hidden MAE over the true hole MAE (median) {ratios}."
    )


def report(metrics: Path) -> str:
    """All tables as one Markdown text."""
    prepare = _read(metrics / "prepare.json")
    completion = _read(metrics / "completion.json")
    evaluate = _read(metrics / "evaluate.json")
    protocol = evaluate.get("protocol", {})
    frames = " / ".join(f"{count} {split}" for split, count in prepare["frames"].items())
    parts = [
        f"Data: {frames} frames, {100 * prepare['invalid_fraction']:.1f} % invalid "
        f"pixels ({prepare['invalid_pixels_mean']:.0f} per native map)"
        + (
            f"; SGBM error on its valid pixels {prepare['sgbm_mae_px']:.3f} px MAE, "
            f"{prepare['sgbm_bad1_pct']:.1f} % bad-1px"
            if "sgbm_mae_px" in prepare
            else ""
        ),
        "",
        "Loop (Table 2; test split):",
        "",
        loop_table(metrics),
        "",
        "Completion network (test split):",
        "",
        markdown(
            [
                "accuracy vs gen K",
                "paper",
                "measured_accuracy",
                "hole MAE px",
                "corrected px %",
                "ms/frame",
                "predict+fill ms/frame",
            ],
            [
                [
                    completion["accuracy"],
                    PAPER_COMPLETION_ACCURACY,
                    completion["measured_accuracy"],
                    completion.get("hole_mae_px"),
                    completion["corrected_pixels"],
                    completion["ms_per_frame"],
                    completion["predict_fill_ms_per_frame"],
                ]
            ],
        ),
        "",
        "Every method on the same test holes (evaluate):",
        "",
        method_table(evaluate),
    ]
    if "spearman_hidden_vs_hole_mae" in protocol:
        parts += [
            "",
            f"Hidden-measurement protocol vs ground truth: Spearman rank correlation "
            f"{protocol['spearman_hidden_vs_hole_mae']:.2f} over the methods; hidden MAE is "
            f"{protocol['median_hidden_over_hole_mae']:.2f}x the true hole MAE (median).",
        ]
    shifted = metrics / "evaluate_shifted.json"
    if shifted.is_file():
        parts += [
            "",
            "The same on the shifted camera no model trained on (evaluate_shifted):",
            "",
            method_table(_read(shifted)),
        ]
    real = metrics / "evaluate_real.json"
    if real.is_file():
        real_metrics = _read(real)
        parts += [
            "",
            f"Real stereo frames, measured by our SGBM and scored against their ground truth "
            f"({real_metrics['frames']} frames, evaluate_real):",
            "",
            method_table(real_metrics, REAL_COLUMNS),
        ]
        parts += [
            "",
            "The same frames, hole MAE px by kind of hole (told apart from the map and the left "
            "view alone):",
            "",
            kinds_table(real_metrics),
        ]
        for key, title in GROUP_COLUMNS if real_metrics.get("groups") else []:
            parts += [
                "",
                f"The same frames, group by group (a group per matcher that measured them): "
                f"{title}",
                "",
                group_table(real_metrics, key),
            ]
        if shifted.is_file():
            parts += [
                "",
                "The learned fill piece by piece: hole MAE px (and over the default's) on every "
                "set",
                "",
                ablation_table(evaluate, _read(shifted), real_metrics),
            ]
        agreement = kinds_agreement(
            {"test split": evaluate, "shifted camera": _read(shifted), "real frames": real_metrics}
        )
        parts += ["", agreement] if agreement else []
    return "\n".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--metrics", type=Path, default=Path("metrics"))
    print(report(parser.parse_args().metrics))


if __name__ == "__main__":
    run_stage("report", main)
