"""evaluate on a tiny tree: every method, both protocols, the JSON table and the panels."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from depthloop.data.hiding import hide_donor_holes
from depthloop.errors import DepthloopError
from depthloop.fill.algorithm1 import fill_holes
from depthloop.fill.classical import MAP_ALONE_FILLS, RGB_GUIDED_FILLS
from depthloop.fill.stereo import STEREO_FILLS
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    encode_disparity,
    frame_path,
    read_disparity,
    read_rgb,
    write_frame_index,
    write_png,
)
from depthloop.learned.encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
from depthloop.learned.filler import guided_filler
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    GUIDED_KIND,
    LOOP_KIND,
    load_checkpoint,
    save_checkpoint,
)
from depthloop.network.unet import UNet
from depthloop.pipeline.evaluate import KIND_PREFIX, evaluate, protocol_agreement
from depthloop.pipeline.methods import Method, baseline_methods, confident_methods, network_methods
from stages import evaluate as evaluate_stage
from stages import evaluate_guided as evaluate_guided_stage
from tests.helpers import ROOT, output_bias, tiny_confidence_table

WIDTH, HEIGHT = 48, 32
TEST_FRAMES = 3
CAMERA = Camera(baseline=0.209, fx=53.0, fy=53.0, u0=24.0, v0=16.0)
LOOP_OFFSET_PX = 0.3  # the stand-in generation K: ground truth + this on every hole
GUIDED = ["gt", "self"]  # the guided fillers of params.yaml's guided.supervisions
DEFAULT_METHODS = [*MAP_ALONE_FILLS, *RGB_GUIDED_FILLS, *STEREO_FILLS, "loop_final", "completion"]
GUIDED_METHODS = [f"{way}_{n}" for n in GUIDED for way in ("guided", "gated")]
METHODS = [*DEFAULT_METHODS, *(f"guided_{n}" for n in GUIDED)]
KINDS = {
    "loop_final": "paper",
    "completion": "paper",
    "guided_gt": "learned",
    "guided_self": "learned",
}
# Hole MAE of the baselines on the ramp below, in px, ground truth / hidden protocol: nearest
# 0.100 / 0.108, telea 0.081 / 0.111, ns 0.042 / 0.065, ip_basic 0.188 / 0.173; bounds with
# ~50 % margin. Filling every hole with the mean measured disparity scores 1.11 px.
# background 0.173 / 0.247 (the farther side of a ramp is always the lower one), weighted
# median 0.135 / 0.136 (guided by random RGB here)
BACKGROUND_TOLERANCE_PX = 0.37
WEIGHTED_MEDIAN_TOLERANCE_PX = 0.2
RAMP_TOLERANCE_PX = {
    "nearest": 0.16,
    "inpaint_telea": 0.16,
    "inpaint_ns": 0.10,
    "ip_basic": 0.28,
    "background": BACKGROUND_TOLERANCE_PX,
    "weighted_median": WEIGHTED_MEDIAN_TOLERANCE_PX,
}
TRIVIAL_FILL_MAE_PX = 0.9


def ramp_codes() -> np.ndarray:
    """Ground truth of every frame: a planar disparity ramp, 2..8.3 px."""
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    return encode_disparity(2.0 + 0.1 * rows + 0.07 * cols)


def write_tree(root: Path, with_ground_truth: bool = True) -> list[Frame]:
    """Prepared tree and generations under ``root``: same ramp, a different hole mask per frame.

    Measured pixels equal the ground truth, so any error is the fill's. Generation K lies in
    ``root / "gen_K"``: measured where measured, ground truth + LOOP_OFFSET_PX on the holes.
    """
    truth = ramp_codes()
    frames = []
    for index in range(TEST_FRAMES):
        frame = Frame("test", "tinytown", 0, index)
        rng = np.random.default_rng(index)
        holes = rng.random((HEIGHT, WIDTH)) < 0.3
        holes[4 + 6 * index : 12 + 6 * index, 8 + 10 * index : 20 + 10 * index] = True
        measured = np.where(holes, np.uint16(0), truth)
        rgb = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
        write_png(frame_path(root, "leftImg8bit", frame), rgb)
        write_png(frame_path(root, "rightImg8bit", frame), rgb)
        write_png(frame_path(root, "disparity", frame), measured)
        if with_ground_truth:
            write_png(frame_path(root, "disparity_gt", frame), truth)
        loop_fill = fill_holes(measured, truth + np.uint16(round(LOOP_OFFSET_PX * 256)))
        write_png(frame_path(root / "gen_K", "disparity", frame), loop_fill)
        camera = frame_path(root, "camera", frame)
        camera.parent.mkdir(parents=True, exist_ok=True)
        camera.write_text(json.dumps(CAMERA.to_dict()))
        frames.append(frame)
    write_frame_index(root / "frames.csv", frames)
    return frames


def tiny_checkpoint(
    path: Path, kind: str, in_channels: int, separable: bool, out_channels: int = 1
) -> Path:
    """A random small U-Net whose outputs sit around 10 px, so every hole gets a value."""
    torch.manual_seed(0)
    args: dict[str, Any] = {
        "in_channels": in_channels,
        "out_channels": out_channels,
        "base_width": 4,
        "depth": 2,
        "separable": separable,
    }
    model = UNet(**args)
    with torch.no_grad():
        model.outc.weight.mul_(0.1)
        output_bias(model).fill_(0.3)
    save_checkpoint(
        path,
        model,
        kind=kind,
        model_args=args,
        target_scale=32.0,
        input_size=(WIDTH, HEIGHT),
        params={},
        extra={"use_rgb": False}
        if kind == COMPLETION_KIND
        else {"residual_fraction": 0.25}
        if kind == GUIDED_KIND
        else None,
    )
    return path


@pytest.fixture
def tree(tmp_path) -> Path:
    root = tmp_path / "prepared"
    write_tree(root)
    tiny_checkpoint(root / "unet_K.pt", LOOP_KIND, 3, separable=False)
    tiny_checkpoint(root / "completion.pt", COMPLETION_KIND, 2, separable=True)
    for name in GUIDED:
        tiny_checkpoint(
            root / "guided" / f"{name}.pt",
            GUIDED_KIND,
            GUIDED_CHANNELS,
            True,
            out_channels=GUIDED_OUTPUTS,
        )
    return root


def all_methods(root: Path) -> dict[str, Method]:
    loop = load_checkpoint(root / "unet_K.pt", LOOP_KIND)
    completion = load_checkpoint(root / "completion.pt", COMPLETION_KIND)
    device = torch.device("cpu")
    guided = {name: load_checkpoint(root / "guided" / f"{name}.pt", GUIDED_KIND) for name in GUIDED}
    networks = network_methods(loop, completion, root / "gen_K", device)
    fillers = {f"guided_{name}": guided_filler(m, device) for name, m in guided.items()}
    return baseline_methods() | networks | confident_methods(fillers)


def run(root: Path, methods: dict[str, Method], **overrides):
    options = {"donor_offset": 1, "panel_frame": 0, "timing_frames": 2} | overrides
    return evaluate(root, root, root / "gen_K", methods, **options)


def test_every_method_fills_every_hole_and_keeps_measured_pixels(tree):
    frame = Frame("test", "tinytown", 0, 2)
    measured = read_disparity(frame_path(tree, "disparity", frame))
    rgb = read_rgb(frame_path(tree, "leftImg8bit", frame))
    methods = all_methods(tree)
    assert sorted(methods) == sorted(METHODS)
    assert (measured == 0).sum() > 100  # the frame has holes to fill
    for name, method in methods.items():
        filled = method.fill(measured, rgb, rgb)
        assert filled.dtype == np.uint16 and filled.shape == measured.shape, name
        assert (filled > 0).all(), f"{name} left holes"
        np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0], err_msg=name)


def test_a_method_that_changes_a_measured_pixel_is_refused(tree):
    def nudge(measured, rgb, right):
        """Fill the holes with 500, and move the first measured pixel by one code."""
        filled = np.where(measured > 0, measured, np.uint16(500))
        first = np.flatnonzero(measured)[0]
        filled.flat[first] += np.uint16(1)
        return filled

    with pytest.raises(DepthloopError, match="changed 1 measured pixels"):
        run(tree, {"nudge": Method(fill=nudge)})


def test_hide_donor_holes_table():
    measured = np.array([[0, 5, 6], [7, 8, 0]], np.uint16)
    donor = np.array([[9, 0, 9], [0, 9, 0]], np.uint16)
    hidden = hide_donor_holes(measured, donor)
    np.testing.assert_array_equal(hidden, [[0, 0, 6], [0, 8, 0]])
    assert hidden.dtype == np.uint16
    with pytest.raises(ValueError, match="differ in size"):
        hide_donor_holes(measured, donor[:, :2])


def test_hidden_protocol_scores_only_the_hidden_pixels(tree):
    """A fill off by exactly 1.5 px on every hole scores 1.5 px only if no visible pixel counts.

    Counting the pixels the method saw (error 0) would pull the MAE below 1.5 and the bad-1px
    share below 100 %; counting the frame's own holes (no measurement, read as 0) would push
    the MAE far above.
    """
    truth = ramp_codes()
    error_codes = np.uint16(1.5 * 256)

    def off_by_1_5(measured, rgb, right):
        return np.where(measured > 0, measured, truth + error_codes).astype(np.uint16)

    metrics, _ = run(tree, {"off": Method(fill=off_by_1_5)})
    row = metrics["off"]
    assert row["hidden_mae_px"] == pytest.approx(1.5, abs=1e-9)
    assert row["hidden_bad1_pct"] == pytest.approx(100.0)
    assert row["hidden_unfilled_pct"] == pytest.approx(0.0)
    assert row["hole_mae_px"] == pytest.approx(1.5, abs=1e-9)  # ground truth: the same ramp
    assert 0.0 < metrics["protocol"]["hidden_pct_of_measured"] < 100.0


def test_hole_errors_are_split_by_kind_of_hole(tree):
    """The band and the three kinds outside it share out the scored holes; a fill off by 1.5
    px everywhere is 1.5 px off in each kind that has holes."""
    truth = ramp_codes()

    def off_by_1_5(measured, rgb, right):
        return np.where(measured > 0, measured, truth + np.uint16(1.5 * 256)).astype(np.uint16)

    row = run(tree, {"off": Method(fill=off_by_1_5)})[0]["off"]
    kinds = ("occlusion", "textureless", "other")
    shares = [row[f"by_kind_{kind}_pct_of_holes"] for kind in kinds]
    assert row["band_pct_of_holes"] + sum(shares) == pytest.approx(100.0)
    for kind, share in zip(kinds, shares, strict=True):
        mae = row[f"by_kind_{kind}_hole_mae_px"]
        assert (mae == pytest.approx(1.5, abs=1e-9)) if share > 0 else np.isnan(mae), kind
    assert sum(share > 0 for share in shares) >= 2  # the tiny tree has holes of several kinds


def test_planar_ramp_is_recovered_by_the_baselines(tree):
    metrics, _ = run(tree, baseline_methods())
    for name, tolerance in RAMP_TOLERANCE_PX.items():
        row = metrics[name]
        assert row["hole_mae_px"] < tolerance, (name, row["hole_mae_px"])
        assert row["hidden_mae_px"] < tolerance, (name, row["hidden_mae_px"])
        assert row["hole_unfilled_pct"] == 0.0
        assert row["measured_accuracy"] == pytest.approx(100.0)  # P^ is the fill: exact there
    trivial = {
        "mean": Method(fill=lambda m, rgb, right: np.where(m > 0, m, np.uint16(m[m > 0].mean())))
    }
    assert run(tree, trivial)[0]["mean"]["hole_mae_px"] > TRIVIAL_FILL_MAE_PX


def test_loop_final_is_generation_k_as_written(tree):
    metrics, _ = run(tree, all_methods(tree))
    # generation K on disk is ground truth + 0.3 px on every hole (quantised to 77 / 256)
    assert metrics["loop_final"]["hole_mae_px"] == pytest.approx(77 / 256, abs=1e-9)
    assert metrics["loop_final"]["hole_unfilled_pct"] == 0.0
    # the hidden protocol runs predict-then-fill on the reduced map: the network, not gen K
    assert metrics["loop_final"]["hidden_mae_px"] > 1.0


def test_without_ground_truth_only_the_hidden_protocol_is_reported(tmp_path):
    root = tmp_path / "real"
    write_tree(root, with_ground_truth=False)
    metrics, panels = run(root, baseline_methods())
    for name in MAP_ALONE_FILLS:
        assert not any(key.startswith("hole_") for key in metrics[name]), name
        assert np.isfinite(metrics[name]["hidden_mae_px"])
    assert "spearman_hidden_vs_hole_mae" not in metrics["protocol"]
    assert panels["nearest"].shape[1] == 3 * WIDTH  # RGB | measured | fill, no ground truth


def test_protocol_agreement_ranks_and_ratio():
    table = {
        "a": {"hidden_mae_px": 1.0, "hole_mae_px": 2.0},
        "b": {"hidden_mae_px": 2.0, "hole_mae_px": 3.0},
        "c": {"hidden_mae_px": 3.0, "hole_mae_px": 12.0},
    }
    agreement = protocol_agreement(table)
    assert agreement["spearman_hidden_vs_hole_mae"] == pytest.approx(1.0)
    assert agreement["median_hidden_over_hole_mae"] == pytest.approx(0.5)  # 0.5, 0.667, 0.25
    table["c"]["hole_mae_px"] = 0.5  # now c ranks best on ground truth, worst when hidden
    assert protocol_agreement(table)["spearman_hidden_vs_hole_mae"] == pytest.approx(-0.5)
    assert protocol_agreement({"a": {"hidden_mae_px": 1.0}}) == {}


def test_protocol_agreement_of_the_kinds_protocol_has_its_own_names():
    table = {
        "a": {"hidden_mae_px": 3.0, "kind_hidden_mae_px": 1.0, "hole_mae_px": 2.0},
        "b": {"hidden_mae_px": 1.0, "kind_hidden_mae_px": 3.0, "hole_mae_px": 4.0},
    }
    donor, kinds = protocol_agreement(table), protocol_agreement(table, KIND_PREFIX)
    assert donor["spearman_hidden_vs_hole_mae"] == pytest.approx(-1.0)
    assert kinds == {
        "kinds_spearman_hidden_vs_hole_mae": pytest.approx(1.0),
        "kinds_median_hidden_over_hole_mae": pytest.approx(0.625),  # 0.5, 0.75
    }


@pytest.mark.parametrize(("option", "value"), [("donor_offset", 3), ("panel_frame", 3)])
def test_bad_evaluate_params_are_refused(tree, option, value):
    with pytest.raises(DepthloopError, match=f"evaluate.{option}"):
        run(tree, baseline_methods(), **{option: value})


def test_main_writes_one_entry_and_one_panel_per_method(tree, tmp_path, monkeypatch):
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    argv = [
        "evaluate",
        *("--prepared", str(tree), "--gen0", str(tree), "--final", str(tree / "gen_K")),
        *("--loop-model", str(tree / "unet_K.pt")),
        *("--completion-model", str(tree / "completion.pt")),
        *("--metrics", "metrics/evaluate.json", "--panels", "metrics/panels/evaluate"),
        *("--plot", "metrics/hole_mae/evaluate.csv"),
    ]
    monkeypatch.setattr(sys, "argv", argv)
    evaluate_stage.main()
    metrics = json.loads((tmp_path / "metrics/evaluate.json").read_text())
    assert [key for key in metrics if isinstance(metrics[key], dict)] == [
        *DEFAULT_METHODS,
        "protocol",
    ]
    for name in DEFAULT_METHODS:
        row = metrics[name]
        for key in ("hole_mae_px", "hole_bad1_pct", "hole_absrel", "hole_unfilled_pct"):
            assert isinstance(row[key], float), (name, key)
        assert isinstance(row["hidden_mae_px"], float) and isinstance(row["hidden_bad1_pct"], float)
        assert row["ms_per_frame"] > 0
        assert row["kind"] == KINDS.get(name, "classical"), name
    assert "ause_px" not in metrics["nearest"]
    assert metrics["frames"] == TEST_FRAMES
    assert -1.0 <= metrics["protocol"]["spearman_hidden_vs_hole_mae"] <= 1.0
    assert metrics["protocol"]["median_hidden_over_hole_mae"] > 0
    panels = sorted(p.name for p in (tmp_path / "metrics/panels/evaluate").iterdir())
    assert panels == sorted(f"{name}.png" for name in DEFAULT_METHODS)
    image = read_rgb(tmp_path / "metrics/panels/evaluate/completion.png")
    assert image.shape[1] == 4 * WIDTH  # RGB | measured | fill | ground truth
    # the bar chart's rows: every method once, best first, its kind and hole MAE as scored
    lines = (tmp_path / "metrics/hole_mae/evaluate.csv").read_text().splitlines()
    assert lines[0] == "method,kind,hole_mae_px"
    rows = [line.split(",") for line in lines[1:]]
    assert sorted(row[0] for row in rows) == sorted(DEFAULT_METHODS)
    maes = [float(row[2]) for row in rows]
    assert maes == sorted(maes)
    for name, kind, mae in rows:
        assert kind == metrics[name]["kind"]
        assert float(mae) == pytest.approx(metrics[name]["hole_mae_px"], abs=1e-4)


def test_the_learned_stage_scores_each_guided_filler_and_its_gate(tree, tmp_path, monkeypatch):
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    table = tiny_confidence_table(tmp_path / "confidence.json")
    argv = [
        "evaluate_guided",
        *("--prepared", str(tree), "--gen0", str(tree), "--final", str(tree / "gen_K")),
        *("--guided", str(tree / "guided"), "--confidence-table", str(table)),
        *("--metrics", "m/evaluate.json", "--panels", "m/panels", "--plot", "m/plot.csv"),
    ]
    monkeypatch.setattr(sys, "argv", argv)
    evaluate_guided_stage.main()
    metrics = json.loads((tmp_path / "m/evaluate.json").read_text())
    assert [
        key for key in metrics if isinstance(metrics[key], dict) and "kind" in metrics[key]
    ] == [*GUIDED_METHODS]
    for name in GUIDED_METHODS:  # a filler with a confidence is scored on how it ranks its errors
        row = metrics[name]
        assert row["kind"] == "learned"
        assert 0 <= row["hole_mae_top50_px"] and row["ause_px"] >= -1e-9
    assert len((tmp_path / "m/plot.csv").read_text().splitlines()) == 1 + len(GUIDED_METHODS)


def test_frame_panel_draws_every_method_at_most_tile_width_wide():
    from depthloop.evaluation.method_panels import (
        PANEL_COLUMNS,
        PANEL_TILE_WIDTH,
        all_methods_panel,
    )
    from depthloop.evaluation.metrics import FrameInputs
    from depthloop.io.cityscapes import Camera

    height, width = 120, 960
    disparity = np.full((height, width), 8.0, np.float32)
    valid = np.ones((height, width), bool)
    valid[:, :40] = False
    measured = encode_disparity(disparity, valid)
    base = FrameInputs(
        *(disparity, disparity, disparity, valid, disparity, valid),
        camera=Camera(0.2, 500.0, 500.0, 480.0, 60.0),
        ground_truth=disparity,
        ground_truth_valid=np.ones_like(valid),
    )
    fills = {f"m{i}": encode_disparity(disparity) for i in range(3)}
    image = all_methods_panel(np.zeros((height, width, 3), np.uint8), measured, base, fills)
    # rgb, measured, 3 fills, ground truth: 6 tiles in rows of PANEL_COLUMNS, each shrunk 2x
    rows = -(-6 // PANEL_COLUMNS)
    assert image.shape[1] == PANEL_COLUMNS * PANEL_TILE_WIDTH and image.dtype == np.uint8
    assert image.shape[0] == rows * (height // 2 + 18)


def test_stereo_fills_need_the_right_views_of_the_tree(tree):
    assert set(baseline_methods()) - set(baseline_methods(right_views=False)) == set(STEREO_FILLS)
    shutil.rmtree(tree / "rightImg8bit")
    with pytest.raises(DepthloopError, match="has no rightImg8bit/, which stereo_background read"):
        run(tree, baseline_methods())
    metrics, _ = run(tree, baseline_methods(right_views=False))
    assert "stereo_background" not in metrics and "background" in metrics


def test_groups_score_each_city_on_its_own_frames(tree, tmp_path):
    """A city's group row is what the pooled row would be on a tree of its frames alone."""
    frames = write_tree(tree)  # the same tree; frame 2 moves to a city of its own
    moved = Frame("test", "othertown", 0, 2)
    for root, kind in [(tree, k) for k in ("leftImg8bit", "rightImg8bit", "disparity")] + [
        (tree, "disparity_gt"),
        (tree, "camera"),
        (tree / "gen_K", "disparity"),
    ]:
        target = frame_path(root, kind, moved)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(frame_path(root, kind, frames[2]), target)
    write_frame_index(tree / "frames.csv", [*frames[:2], moved])
    methods = {name: all_methods(tree)[name] for name in ("background", "guided_gt")}
    metrics, _ = run(tree, methods, group_by_city=True)
    assert list(metrics["groups"]) == ["tinytown", "othertown"]
    assert [metrics["groups"][city]["frames"] for city in ("tinytown", "othertown")] == [2, 1]
    write_frame_index(tree / "frames.csv", frames[:2])
    alone, _ = run(tree, methods)
    scored = ("hole_mae_px", "band_hole_mae_px", "hole_mae_top50_px", "expected_over_mae")
    for name in methods:
        group = metrics["groups"]["tinytown"][name]
        for key in (key for key in scored if key in alone[name]):
            assert group[key] == pytest.approx(alone[name][key]), (name, key)
    assert "hole_mae_top50_px" in metrics["groups"]["othertown"]["guided_gt"]
    assert "groups" not in alone


def test_table_row_holds_the_table_fields_and_the_completion_timing_under_short_names():
    from depthloop.pipeline.scoring import COMPLETION_TIMING, TABLE_FIELDS, table_row

    scores = {field: float(i) for i, field in enumerate(TABLE_FIELDS)} | {"absrel": 9.0}
    assert table_row(scores) == {field: float(i) for i, field in enumerate(TABLE_FIELDS)}
    timed = table_row(
        scores | {"ms_per_frame": 7.0, "predict_fill_ms_per_frame": 30.0}, COMPLETION_TIMING
    )
    assert timed["ms_per_frame"] == 7.0 and timed["predict_fill_ms"] == 30.0
    assert "absrel" not in timed  # every other score stays in the scores file
