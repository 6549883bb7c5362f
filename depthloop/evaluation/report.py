"""The metrics files as the paper's Table 2 and the comparison tables, in Markdown.

``dvc metrics show`` prints Table 2; this prints every table, the learned family's rows
(experiments/guided/metrics/, where its pipeline ran) beside the default's, and writes the
pages generated from them: ``python -m depthloop.evaluation.report [--write]`` prints
docs/results.md, or with ``--write`` writes it and the README's table of which fill to use.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from depthloop.errors import file_error, run_stage
from depthloop.io.atomic import write_text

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
    """Table 2 (one row per iteration, from its scores file) with the paper's numbers beside."""
    paths = sorted(
        (metrics / "scores").glob("iter_*.json"), key=lambda p: int(p.stem.split("_")[1])
    )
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


SET_FILES = {  # the scored sets, real frames first: file -> title
    "evaluate_real.json": "real frames",
    "evaluate.json": "embedded test split",
    "evaluate_shifted.json": "shifted camera",
}
DEFAULT_ROW = "stereo_background"
# what each row of the README's table is for (the rows: these, then the best of each kind on
# each set, at most CHOICE_ROWS in all)
USES = {
    "stereo_background": "the default: reads the left and the right view",
    "background": "the default without a right view: the map alone",
    "weighted_median": "the map and the left view, no right view",
    "completion": "the paper's completion network: the map in one pass",
    "loop_final": "the paper's loop, K predict + fill rounds",
}
LEARNED_CHECKPOINT = "experiments/guided/models/{}.pt"  # the learned pipeline's, by name


def learned_use(name: str) -> str:
    """How to fill with the learned row ``name`` (``guided_<model>`` or ``gated_<model>``)."""
    way, _, model = name.partition("_")
    option = f"`--model {LEARNED_CHECKPOINT.format(model)}`" + (
        " `--gated`" if way == "gated" else ""
    )
    return f"learned, opt in (experiments/guided/dvc.yaml): {option}"


CHOICE_ROWS = 8


def scored_sets(metrics: Path, learned: Path | None = None) -> dict[str, dict]:
    """Each set's method rows (file -> method -> row), the learned family's rows beside the
    default's where ``learned`` holds that set's file."""
    sets = {}
    for name in SET_FILES:
        table = _read(metrics / name)
        rows = {n: v for n, v in table.items() if isinstance(v, dict) and "kind" in v}
        if learned is not None and (learned / name).is_file():
            extra = _read(learned / name)
            rows |= {n: v for n, v in extra.items() if isinstance(v, dict) and "kind" in v}
        sets[name] = rows
    return sets


def choice_table(metrics: Path, learned: Path | None = None) -> str:
    """Which fill to use: the default, the map-only and RGB-only fills, and the best method of
    each kind on each set, with their hole MAE (px) on every set and ms per frame on the real
    frames; the README's table."""
    sets = scored_sets(metrics, learned)
    names = [name for name in USES if name in sets["evaluate_real.json"]]
    for rows in sets.values():
        for kind in ("classical", "paper", "learned"):
            ranked = sorted(
                (n for n, row in rows.items() if row["kind"] == kind),
                key=lambda n: rows[n]["hole_mae_px"],
            )
            if ranked and ranked[0] not in names:
                names.append(ranked[0])
    real = sets["evaluate_real.json"]
    table = [
        [
            f"`{name}`",
            USES.get(name) or learned_use(name),
            *[rows.get(name, {}).get("hole_mae_px") for rows in sets.values()],
            real.get(name, {}).get("ms_per_frame"),
        ]
        for name in names[:CHOICE_ROWS]
    ]
    header = ["fill", "use", *[f"{title} hole MAE px" for title in SET_FILES.values()]]
    return markdown([*header, "real ms/frame"], table)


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


# the hole MAE by kind of hole (``depthloop.stereo.holes.kind_map``, from the map and the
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
    ("gated_gt", "guided_gt, the default's value where its table expects less error"),
    ("gated_self", "guided_self, gated the same way"),
]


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


RESULTS_PAGE = Path("docs/results.md")
README = Path("README.md")
# the README's generated block: between these two lines, choice_table of the committed metrics
CHOICE_BEGIN = "<!-- which-fill: generated by python -m depthloop.evaluation.report --write -->"
CHOICE_END = "<!-- /which-fill -->"
# ... and between these, times_text of metrics/fresh_clone.json (python -m tools.fresh_clone)
TIMES_BEGIN = "<!-- times: generated by python -m depthloop.evaluation.report --write -->"
TIMES_END = "<!-- /times -->"
LEARNED_METRICS = Path("experiments/guided/metrics")

INTRODUCTION = """\
Every number on this page is read from the committed metrics: `metrics/` (the default pipeline,
`dvc repro`) and `experiments/guided/metrics/` (the learned family's own pipeline, `dvc repro
experiments/guided/dvc.yaml`), by `python -m depthloop.evaluation.report --write`, which writes
this page; a test holds it to them. What each version measured, and how the methods came to be,
is in [history.md](history.md).

Three test sets, none trained or early-stopped on: the embedded test split (`evaluate`), the
same renderer with another camera and resolution (`evaluate_shifted`), and real stereo pairs
with ground truth, each measured by three matchers, so that no result rests on one matcher's
holes (`evaluate_real`). Every method fills the same holes at the frame's own resolution, as
`depthloop fill` runs it, and keeps every measured pixel bit-exact. A row's `kind` says what
it is: `classical`, `paper` (the reproduction) or `learned` (ours, opt in). Three protocols:
the hole pixels against ground truth (`hole_*`); measured pixels hidden under another frame's
holes (`hidden_*`, usable on data without ground truth); and measured pixels hidden in the
frame's own kinds of hole (`kind_hidden_*`). How far the last two can be trusted is said where
they are printed."""

LOOP_TEXT = """\
The paper's Eq. 3 (`accuracy`) scores each iteration against its own training target, the
generation before it, and so is circular: a model that copies its target scores 100. Eq. 4
(`corrected_pixels`) counts the holes that hold a value, right or wrong. The honest columns
are Eq. 3 on the measured pixels only (`measured_accuracy`) and the error at the holes against
the renderer's exact disparity (`hole MAE px`, `hole bad-1px %`)."""

DEFAULT_TEXT = """\
The default, `stereo_background`, reads the right view too. A matcher leaves the left-border
band unmeasured because its candidates fall off the image, not because the right camera does
not see it: the fill matches the band again with the project's SGBM on the pair padded on the
left, keeps a disparity only where its match lies inside the right image, SGBM's own checks
pass and it agrees with the map's measurements, and fills every other hole with the background
fill, the farther of each hole's row neighbours. At holes of the other kinds it offers the
deepest and the nearest measurement nearby, and takes the one the right view matches clearly
better (`depthloop.fill.stereo`). Without a right view the default is the background fill, the
best fill of the disparity map alone."""

LEARNED_TEXT = """\
The learned guided filler (`depthloop.learned`) mixes four classical fills per pixel with a
small U-Net, adds a bounded residual and states its expected error; gated, it keeps the
default's value wherever the default's calibrated table expects less error than the network
does. It is trained on our street renders, with their ground truth (`gt`) or self-supervised on
measured pixels hidden like holes (`self`). It lives in a pipeline of its own because it wins
only on frames like the ones it was trained on; each row below is over the default's on the
same set."""


def _ratio_sentence(sets: dict[str, dict], name: str) -> str:
    """``name``'s hole MAE over the default's on each set, as one clause."""
    parts = []
    for file, title in SET_FILES.items():
        rows = sets[file]
        if name in rows and DEFAULT_ROW in rows:
            ratio = rows[name]["hole_mae_px"] / rows[DEFAULT_ROW]["hole_mae_px"]
            parts.append(f"{ratio:.2f}x on the {title}")
    return ", ".join(parts)


def completion_table(metrics: Path) -> str:
    """The completion network's row: accuracy against generation K beside the paper's, the
    honest columns and its speed against predict + fill, measured in the same run."""
    completion = _read(metrics / "scores" / "completion.json")
    header = ["accuracy vs gen K", "paper", "measured_accuracy", "hole MAE px"]
    header += ["corrected px %", "ms/frame", "predict+fill ms/frame"]
    row = [completion["accuracy"], PAPER_COMPLETION_ACCURACY, completion["measured_accuracy"]]
    row += [completion.get("hole_mae_px"), completion["corrected_pixels"]]
    row += [completion["ms_per_frame"], completion["predict_fill_ms_per_frame"]]
    return markdown(header, [row])


def data_line(metrics: Path) -> str:
    """The embedded data in one line (the paper's Appendix A: invalid pixels per map)."""
    prepare = _read(metrics / "prepare.json")
    frames = " / ".join(f"{count} {split}" for split, count in prepare["frames"].items())
    line = (
        f"Data: {frames} frames, {100 * prepare['invalid_fraction']:.1f} % invalid "
        f"pixels ({prepare['invalid_pixels_mean']:.0f} per native map)"
    )
    if "sgbm_mae_px" in prepare:
        line += (
            f"; SGBM error on its valid pixels {prepare['sgbm_mae_px']:.3f} px MAE, "
            f"{prepare['sgbm_bad1_pct']:.1f} % bad-1px"
        )
    return line + "."


def _with_learned(table: dict, learned: Path | None, name: str) -> dict:
    """A set's metrics with the learned family's rows of the same set added, where it ran."""
    if learned is None or not (learned / name).is_file():
        return table
    extra = _read(learned / name)
    rows = {n: v for n, v in extra.items() if isinstance(v, dict) and "kind" in v}
    groups = {
        group: table.get("groups", {}).get(group, {}) | rows_of_group
        for group, rows_of_group in extra.get("groups", {}).items()
    }
    merged = table | rows
    return merged | ({"groups": table.get("groups", {}) | groups} if groups else {})


def report(metrics: Path, learned: Path | None = None) -> str:
    """docs/results.md: every table of the committed metrics, the learned family's rows
    (``learned``: experiments/guided/metrics/, where its pipeline ran) beside the default's."""
    scores = _read(metrics / "scores" / f"iter_{_last_iteration(metrics)}.json")
    first = _read(metrics / "scores" / "iter_1.json")
    k = _last_iteration(metrics)
    evaluate = _with_learned(_read(metrics / "evaluate.json"), learned, "evaluate.json")
    shifted = _with_learned(
        _read(metrics / "evaluate_shifted.json"), learned, "evaluate_shifted.json"
    )
    real = _with_learned(_read(metrics / "evaluate_real.json"), learned, "evaluate_real.json")
    sets = {"evaluate.json": evaluate, "evaluate_shifted.json": shifted, "evaluate_real.json": real}
    rows = {file: {n: v for n, v in t.items() if isinstance(v, dict) and "kind" in v}
            for file, t in sets.items()}  # fmt: skip
    paper_first, paper_last = PAPER_TABLE_2[1][0], PAPER_TABLE_2[max(PAPER_TABLE_2)][0]
    parts = [
        "# Results",
        "",
        "[Back to the README](../README.md).",
        "",
        INTRODUCTION,
        "",
        "## The paper's Table 2 (test split)",
        "",
        LOOP_TEXT,
        "",
        f"Eq. 3 accuracy rises from {first['accuracy']:.2f} % at k = 1 to "
        f"{scores['accuracy']:.2f} % at k = {k} (the paper: {paper_first} to {paper_last}); the "
        f"hole MAE goes from {first['hole_mae_px']:.2f} to {scores['hole_mae_px']:.2f} px.",
        "",
        loop_table(metrics),
        "",
        "The completion network (the paper's second U-Net, generation 0 to generation K):",
        "",
        completion_table(metrics),
        "",
        data_line(metrics),
        "",
        "## Which fill: every method on the same holes",
        "",
        DEFAULT_TEXT,
        "",
    ]
    for file, title in SET_FILES.items():
        table = sets[file]
        columns = REAL_COLUMNS if file == "evaluate_real.json" else METHOD_COLUMNS
        parts += [f"The {title} ({table['frames']} frames, {file[:-5]}):", ""]
        parts += [method_table(table, columns), ""]
        protocol = table.get("protocol", {})
        if "spearman_hidden_vs_hole_mae" in protocol:
            parts += [
                f"Hidden-measurement protocol against ground truth here: Spearman rank "
                f"correlation {protocol['spearman_hidden_vs_hole_mae']:.2f} over the methods; "
                f"hidden MAE {protocol['median_hidden_over_hole_mae']:.2f}x the true hole MAE "
                "(median).",
                "",
            ]
    parts += [
        "## The real frames, hole by hole",
        "",
        "Hole MAE px by kind of hole, told apart from the map and the left view alone:",
        "",
        kinds_table(real),
        "",
    ]
    for key, title in GROUP_COLUMNS if real.get("groups") else []:
        parts += [f"Group by group (one per matcher that measured the frames): {title}", ""]
        parts += [group_table(real, key), ""]
    learned_rows = [n for n, _ in ABLATION_ROWS if n in rows["evaluate_real.json"]]
    if learned_rows:
        parts += ["## The learned family (opt in)", "", LEARNED_TEXT, ""]
        parts += [ablation_table(evaluate, shifted, real), ""]
        for name in learned_rows:
            parts.append(
                f"- `{name}`, its hole MAE over the default's: {_ratio_sentence(rows, name)}."
            )
        parts.append("")
    else:
        parts += ["## The learned family (opt in)", "", LEARNED_TEXT, ""]
        parts += ["Its pipeline has not run here: `dvc repro experiments/guided/dvc.yaml`.", ""]
    agreement = kinds_agreement(
        {"test split": evaluate, "shifted camera": shifted, "real frames": real}
    )
    parts += [agreement] if agreement else []
    return "\n".join(parts).rstrip("\n") + "\n"


def _last_iteration(metrics: Path) -> int:
    """K: the last iteration with a scores file."""
    ks = [int(p.stem.split("_")[1]) for p in (metrics / "scores").glob("iter_*.json")]
    if not ks:
        raise file_error(metrics / "scores", "holds no iter_<k>.json; run dvc repro first")
    return max(ks)


def times_text(metrics: Path) -> str:
    """How long the README's two commands took from a fresh clone (``tools.fresh_clone``)."""
    times = _read(metrics / "fresh_clone.json")
    steps = {row["step"]: row["s"] for row in times["first_command"]}
    install = sum(s for step, s in steps.items() if step.startswith("pip install"))
    every = ", every stage running" if times["every_stage"] else ""
    text = (
        f"From a fresh clone of {times['commit']} on {times['cores']} CPU cores (load average "
        f"{times['load_average_at_start']:.1f} at the start), the first command took "
        f"{times['first_command_s'] / 60:.1f} minutes: {install:.0f} s to install, `dvc repro` "
        f"{steps['dvc repro']:.0f} s{every} (`python -m tools.fresh_clone`)."
    )
    if "pytest_s" in times:
        text += (
            f" The second, from a fresh clone of {times['second_command_commit']}, took "
            f"{times['second_command_s'] / 60:.1f} minutes, pytest "
            f"{times['pytest_s'] / 60:.1f} of them for {times['tests_passed']} tests."
        )
    return text


def readme_with_block(readme: str, begin: str, end: str, text: str) -> str:
    """``readme`` with the block between the lines ``begin`` and ``end`` replaced by ``text``."""
    if begin not in readme or end not in readme:
        raise file_error(README, f"has no {begin!r} ... {end!r} block")
    head, rest = readme.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{text}\n{end}{tail}"


def readme_with_choice(readme: str, table: str) -> str:
    """``readme`` with the block between CHOICE_BEGIN and CHOICE_END replaced by ``table``."""
    return readme_with_block(readme, CHOICE_BEGIN, CHOICE_END, table)


SPEED_PAGE = Path("docs/speed.md")
PAPER_COMPLETION_MS, PAPER_PREDICT_FILL_MS = 19, 806  # the paper's timings, on its GPU

SPEED_TEXT = """\
Each benchmark of `tools/` runs alone, and `python -m tools.speed --out metrics/bench.json`
runs them in one run and writes their numbers to `metrics/bench.json`, from which this page is
generated (`python -m depthloop.evaluation.report --write`). Compare rows of one run only: the
machine may be shared, and the header of each run gives its load.

{modules}

The paper times its completion network at {completion} ms per frame against {loop} ms for
predict + fill on a GPU; the `target` column holds the project's targets on 2 CPU cores. The
pipeline's own timings of the paper's networks, measured in the same run as their scores, are
the completion row of Table 2 ([results.md](results.md))."""


BENCH_MODULES = [
    (
        "`tools.network_speed`",
        "at 480x320: the paper's per-pixel fill loop, the vectorised fill, the nearest fill, "
        "predict + fill, the completion network and the guided filler, in torch eager and ONNX "
        "Runtime, batch 1 and 8",
    ),
    (
        "`tools.native`",
        "a tree of 2048x1024 frames through `depthloop fill`, per method, in a fresh process "
        "each, against the I/O floor: the same tree read and written through the command's "
        "pipelined reader and writer, with no fill",
    ),
    ("`tools.png_levels`", "the PNG writer's settings on filled 2048x1024 maps"),
    (
        "`tools.tradeoff`",
        "completion designs (width, depth, separable convolutions): speed, and accuracy after "
        "training",
    ),
]


def speed_page(bench: dict) -> str:
    """docs/speed.md from ``tools.speed``'s ``metrics/bench.json``: the 480x320 rows, and each
    method through the command at native size against its I/O floor."""
    rows = [
        [
            row["method"],
            row["backend"],
            row["params"],
            row["ms_per_frame"].get("batch_1"),
            row["ms_per_frame"].get("batch_8"),
            row.get("target_ms"),
        ]
        for row in bench.get("rows", [])
    ]
    native = sorted(
        key[: -len("_native_s_per_frame")] for key in bench if key.endswith("_native_s_per_frame")
    )
    native_rows = [
        [
            f"`{name}`",
            bench[f"{name}_native_s_per_frame"],
            bench.get(f"{name}_native_floor_ratio"),
            bench.get(f"{name}_native_own_floor_ratio"),
            bench.get(f"{name}_native_peak_rss_mb"),
        ]
        for name in native
    ]
    modules = markdown(["module", "what it times"], [list(row) for row in BENCH_MODULES])
    text = SPEED_TEXT.format(
        modules=modules, completion=PAPER_COMPLETION_MS, loop=PAPER_PREDICT_FILL_MS
    )
    parts = ["# Speed", "", "[Back to the README](../README.md).", "", text, ""]
    parts += [f"The last run: {bench.get('setup', '')}.", ""]
    header = ["row", "backend", "params", "batch 1 ms", "batch 8 ms", "target ms"]
    parts += [markdown(header, rows), ""]
    if native_rows:
        size, frames = bench.get("native_size", ""), bench.get("native_frames", "")
        parts += [
            f"Through `depthloop fill`, {frames} frames of {size} (`io_floor*` rows: the I/O "
            "floor of the inputs each method reads; a method's own floor is the one of what "
            "it reads):",
            "",
        ]
        header = ["method", "s per frame", "x the floor", "x its own floor", "peak RSS MB"]
        parts += [markdown(header, native_rows), ""]
    return "\n".join(parts).rstrip("\n") + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--metrics", type=Path, default=Path("metrics"))
    parser.add_argument("--learned", type=Path, default=LEARNED_METRICS)
    parser.add_argument(
        "--write", action="store_true", help="write docs/results.md and the README's table"
    )
    args = parser.parse_args()
    learned = args.learned if args.learned.is_dir() else None
    page = report(args.metrics, learned)
    if not args.write:
        print(page, end="")
        return
    write_text(RESULTS_PAGE, page)
    bench = args.metrics / "bench.json"
    if bench.is_file():
        write_text(SPEED_PAGE, speed_page(_read(bench)))
    readme = readme_with_choice(README.read_text(), choice_table(args.metrics, learned))
    if (args.metrics / "fresh_clone.json").is_file():
        readme = readme_with_block(readme, TIMES_BEGIN, TIMES_END, times_text(args.metrics))
    write_text(README, readme)
    print(f"report: wrote {RESULTS_PAGE}, {SPEED_PAGE} and the tables of {README}")


if __name__ == "__main__":
    run_stage("report", main)
