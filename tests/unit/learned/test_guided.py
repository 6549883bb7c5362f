"""The guided filler: its input, inference, losses, hole shapes, training, and the two
classical fills it is measured against (background, weighted median)."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pytest
import torch
from scipy import ndimage

from depthloop.data.hiding import grow_sideways, hide_like_holes
from depthloop.errors import DepthloopError
from depthloop.evaluation.metrics import sparsification
from depthloop.fill.candidates import CANDIDATES, candidate_fills
from depthloop.fill.classical import (
    background_from_sides,
    fill_background,
    fill_row_interpolation,
    fill_weighted_median,
    interpolation_from_sides,
    line_sides,
)
from depthloop.fill.confidence import confidence_from_scale
from depthloop.fill.runtime import MAX_SESSIONS, NetworkRunner, resolve_runtime
from depthloop.io.cityscapes import (
    decode_disparity,
    encode_disparity,
    read_frame_index,
)
from depthloop.learned.dataset import GuidedDataset
from depthloop.learned.encoding import (
    CANDIDATE_CHANNEL,
    DISTANCE_CHANNEL,
    DISTANCE_NORM,
    GUIDED_CHANNELS,
    GUIDED_OUTPUTS,
    guided_input,
    guided_prediction,
)
from depthloop.learned.guided import (
    guided_fill,
    guided_result,
    network_input,
    network_stride,
    residual_fraction_of,
    upsampled,
)
from depthloop.learned.loss import (
    GuidedObjective,
    laplace_nll,
    occluded_in_right_view,
    photometric_error,
)
from depthloop.learned.train import train_guided_filler
from depthloop.network.checkpoint import GUIDED_KIND, LoadedModel, load_checkpoint
from depthloop.network.unet import UNet
from depthloop.training.trainer import TrainConfig


def plane(height: int = 24, width: int = 40, seed: int = 0):
    """A disparity ramp (4..~10 px) with ~40 % holes, and a colour image that follows it."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    disparity = (4 + 0.1 * cols + 0.05 * rows).astype(np.float32)
    valid = rng.random((height, width)) > 0.4
    rgb = np.stack([disparity * 20, cols * 5, rows * 9], -1).clip(0, 255).astype(np.uint8)
    return disparity, valid, rgb


def tiny_guided(seed: int = 0) -> LoadedModel:
    torch.manual_seed(seed)
    args: dict[str, Any] = {"in_channels": GUIDED_CHANNELS, "out_channels": GUIDED_OUTPUTS}
    args |= {"base_width": 4, "depth": 2, "separable": True}
    model = UNet(**args).eval()
    return LoadedModel(model, GUIDED_KIND, args, 1.0, (40, 24), {}, {"residual_fraction": 0.25})


def test_input_is_the_same_for_a_frame_at_any_disparity_scale():
    disparity, valid, rgb = plane()
    x1, scale1 = guided_input(disparity, valid, rgb)
    x2, scale2 = guided_input(disparity * 3, valid, rgb)
    assert x1.shape == (GUIDED_CHANNELS, 24, 40) and x1.dtype == np.float32
    assert scale2 == pytest.approx(3 * scale1)
    np.testing.assert_allclose(x1, x2, rtol=1e-5, atol=1e-6)
    assert np.all(x1[0][~valid] == 0) and np.array_equal(x1[1] > 0, valid)
    np.testing.assert_allclose(x1[3] * scale1, fill_background(disparity, valid), rtol=1e-6)


def test_candidates_are_classical_fills_that_keep_measured_pixels():
    disparity, valid, _ = plane()
    valid[3] = False  # a row and a column without a measurement take the 2-D nearest pixel
    valid[:, 5] = False
    candidates, distance = candidate_fills(disparity, valid)
    assert candidates.shape == (len(CANDIDATES), *disparity.shape)
    assert np.all(candidates[:, valid] == disparity[valid]) and np.isfinite(candidates).all()
    for candidate, classical in zip(
        candidates[1:],
        [
            fill_background(disparity, valid),
            fill_background(disparity, valid, axis=0),
            fill_row_interpolation(disparity, valid),
        ],
        strict=True,
    ):
        empty_line = (~valid.any(1, keepdims=True)) | (~valid.any(0, keepdims=True))
        np.testing.assert_array_equal(candidate[~empty_line], classical[~empty_line])
    # OpenCV's nearest measurement: the nearest and its distance, up to its metric's 1 px
    exact_distance = ndimage.distance_transform_edt(~valid)
    points = np.indices(valid.shape).reshape(2, -1).T
    measured = np.argwhere(valid)
    gaps = np.hypot(*(points[:, None] - measured[None]).transpose(2, 0, 1))  # pixel x measured
    same_value = candidates[0].reshape(-1, 1) == disparity[valid][None]
    taken = np.where(same_value, gaps, np.inf).min(1).reshape(valid.shape)
    assert np.all(taken <= exact_distance + 1.0)  # a nearest measurement, up to near-ties
    np.testing.assert_allclose(distance, exact_distance, atol=1.0)
    assert np.all(distance[valid] == 0) and np.all(distance[~valid] >= 1)


@pytest.mark.parametrize("hole_share", [0.1, 0.575, 0.95])
def test_candidates_equal_the_classical_fills_from_line_sides_bit_for_bit(hole_share):
    rng = np.random.default_rng(3)
    disparity = rng.uniform(0.5, 60, (37, 53)).astype(np.float32)
    valid = rng.random(disparity.shape) > hole_share
    valid[5], valid[:, 7] = False, False  # an empty row and an empty column
    valid[:, 9], valid[0, 9] = False, True  # a column measured at one end only
    valid[:, -1] = False  # runs that end at the border
    candidates, _ = candidate_fills(disparity, valid)
    # the classical functions from line sides, as the fills were built before the hole runs
    nearest = candidates[0]
    sides = line_sides(disparity, valid, axis=1)
    columns = line_sides(disparity.T.copy(), valid.T.copy(), axis=1)
    expected = [
        background_from_sides(sides, disparity, valid, 1, nearest),
        background_from_sides(columns, disparity.T.copy(), valid.T.copy(), 1, nearest.T).T,
        interpolation_from_sides(sides, disparity, valid, nearest),
    ]
    for candidate, classical in zip(candidates[1:], expected, strict=True):
        assert candidate.dtype == np.float32
        np.testing.assert_array_equal(candidate.view(np.uint32), classical.view(np.uint32))
    # the empty row and column: the 2-D nearest in the row fills and the column fill
    assert np.all(candidates[[1, 3], 5] == nearest[5]) and np.all(
        candidates[2, :, 7] == nearest[:, 7]
    )


def test_network_input_subsamples_the_full_size_input():
    disparity, valid, rgb = plane(30, 45)
    full, scale = guided_input(disparity, valid, rgb)
    x, candidates, coarse_scale = network_input(disparity, valid, rgb, stride=3)
    assert coarse_scale == scale and candidates.shape == (len(CANDIDATES), 30, 45)
    expected = full[:, 1::3, 1::3].copy()
    distance = np.expm1(expected[DISTANCE_CHANNEL] * DISTANCE_NORM) / 3
    expected[DISTANCE_CHANNEL] = np.log1p(distance) / DISTANCE_NORM
    np.testing.assert_allclose(x, expected, rtol=1e-5, atol=1e-6)
    assert network_stride(2048, 768) == 3 and network_stride(741, 768) == 1
    assert network_stride(2048, None) == 1


@pytest.mark.parametrize("size", [(24, 40), (17, 33)])
def test_fill_keeps_measured_codes_and_gives_a_confidence_everywhere(size):
    disparity, valid, rgb = plane(*size)
    codes = encode_disparity(disparity, valid)
    loaded = tiny_guided()
    runner = NetworkRunner(loaded.model, torch.device("cpu"), "torch")
    filled, confidence = guided_fill(loaded, codes, rgb, runner, max_width=size[1] // 2)
    assert filled.shape == codes.shape and filled.dtype == np.uint16
    np.testing.assert_array_equal(filled[valid], codes[valid])
    assert (filled > 0).all()  # predictions are clamped at 0 px, a valid code
    assert confidence.dtype == np.float32 and np.all(confidence[valid] == 1.0)
    assert np.all((confidence[~valid] > 0) & (confidence[~valid] < 1))


@pytest.mark.parametrize("max_width", [None, 20])
def test_fill_at_the_holes_equals_the_mixture_of_the_full_size_output(max_width):
    disparity, valid, rgb = plane(24, 40)
    codes = encode_disparity(disparity, valid)
    loaded = tiny_guided()
    runner = NetworkRunner(loaded.model, torch.device("cpu"), "torch")
    filled, confidence = guided_fill(loaded, codes, rgb, runner, max_width=max_width)
    # the frame's whole candidates and the network's output resized to the whole frame
    stride = network_stride(40, max_width)
    x, candidates, scale = network_input(*decode_disparity(codes), rgb, stride)
    raw = upsampled(runner(x), 24, 40)
    expected = guided_result(codes, candidates, raw, scale, residual_fraction_of(loaded))
    np.testing.assert_array_equal(filled, expected[0])
    np.testing.assert_array_equal(confidence, expected[1])


def test_onnxruntime_fills_as_torch_does_within_one_code():
    disparity, valid, rgb = plane(33, 50)
    codes = encode_disparity(disparity, valid)
    loaded = tiny_guided()
    fills = {
        runtime: guided_fill(loaded, codes, rgb, NetworkRunner(loaded.model, cpu, runtime), None)
        for runtime, cpu in (("torch", torch.device("cpu")), ("onnxruntime", torch.device("cpu")))
    }
    torch_fill, ort_fill = fills["torch"], fills["onnxruntime"]
    # the encoding's step is 1/256 px: the runtimes round the same mixture to codes 1 apart
    assert int(np.abs(torch_fill[0].astype(int) - ort_fill[0].astype(int)).max()) <= 1
    np.testing.assert_allclose(torch_fill[1], ort_fill[1], atol=1e-4)
    assert resolve_runtime("auto", torch.device("cpu")) == "onnxruntime"
    assert resolve_runtime("auto", torch.device("cuda")) == "torch"
    with pytest.raises(DepthloopError, match="CPU"):
        resolve_runtime("onnxruntime", torch.device("cuda"))
    with pytest.raises(DepthloopError, match="runtime 'tensorrt': give one of auto, torch"):
        resolve_runtime("tensorrt", torch.device("cpu"))


def test_onnxruntime_runner_traces_for_threads_that_meet_a_size_at_once():
    # torch.onnx.export keeps its state in module globals: two threads tracing at once (the
    # first frames on a Dask worker with two threads) failed with "GLOBALS.in_onnx_export"
    loaded = tiny_guided()
    x = np.random.default_rng(0).random((GUIDED_CHANNELS, 16, 24), dtype=np.float32)
    expected = NetworkRunner(loaded.model, torch.device("cpu"), "onnxruntime")(x)
    runner = NetworkRunner(loaded.model, torch.device("cpu"), "onnxruntime")
    start = threading.Barrier(4)

    def run(_: int) -> np.ndarray:
        start.wait()
        return runner(x)

    with ThreadPoolExecutor(4) as pool:
        for out in pool.map(run, range(4)):
            np.testing.assert_array_equal(out, expected)


def test_onnxruntime_runner_keeps_the_sizes_it_used_last():
    # a session holds about 100 MB at a frame's network size: a tree of many sizes must not
    # keep one for each
    loaded = tiny_guided()
    runner = NetworkRunner(loaded.model, torch.device("cpu"), "onnxruntime")
    rng = np.random.default_rng(0)
    inputs = [rng.random((GUIDED_CHANNELS, 8, 8 + i), dtype=np.float32) for i in range(6)]
    first = [runner(x) for x in inputs]
    assert list(runner._sessions) == [x.shape for x in inputs[-MAX_SESSIONS:]]
    runner(inputs[-MAX_SESSIONS])  # used again: the last to go
    assert next(reversed(runner._sessions)) == inputs[-MAX_SESSIONS].shape
    # a size dropped and met again is traced again, to the same output
    np.testing.assert_array_equal(runner(inputs[0]), first[0])
    assert len(runner._sessions) == MAX_SESSIONS and inputs[0].shape in runner._sessions


def test_prediction_mixes_the_candidates_within_a_bounded_residual():
    x = torch.rand(1, GUIDED_CHANNELS, 4, 5)
    candidates = x[:, CANDIDATE_CHANNEL : CANDIDATE_CHANNEL + len(CANDIDATES)]
    raw = torch.zeros(1, GUIDED_OUTPUTS, 4, 5)
    raw[:, 1] = 50.0  # all the weight on the second candidate
    raw[:, -1] = 100.0  # log scale clamped
    disparity, log_scale = guided_prediction(raw, x, residual_fraction=0.0)
    torch.testing.assert_close(disparity[:, 0], candidates[:, 1])
    assert float(log_scale.max()) == 3.0
    # equal weights: the candidates' mean; a saturated residual moves it by the bound at most
    raw[:, 1] = 0.0
    raw[:, len(CANDIDATES)] = 100.0
    shifted, _ = guided_prediction(raw, x, residual_fraction=0.25)
    spread = candidates.amax(1) - candidates.amin(1)
    torch.testing.assert_close(shifted[:, 0], candidates.mean(1) + 0.25 * spread)
    # whatever the raw output, the fill stays within the candidates' range widened by the bound
    wild, _ = guided_prediction(torch.randn(1, GUIDED_OUTPUTS, 4, 5) * 1e3, x, 0.25)
    assert bool((wild[:, 0] <= candidates.amax(1) + 0.25 * spread + 1e-6).all())
    assert bool((wild[:, 0] >= candidates.amin(1) - 0.25 * spread - 1e-6).all())
    np.testing.assert_allclose(confidence_from_scale(np.array([0.0, 1.0, 3.0])), [1, 0.5, 0.25])


def test_laplace_nll_table():
    target = torch.tensor([[[[1.0, 2.0, 5.0]]]])
    disparity = torch.tensor([[[[1.0, 3.0, 0.0]]]])
    log_scale = torch.tensor([[[[0.0, np.log(2.0), 0.0]]]], dtype=torch.float32)
    mask = torch.tensor([[[[True, True, False]]]])
    # pixel 1: 0 / 1 + 0 = 0; pixel 2: 1 / 2 + log 2; pixel 3 is masked out
    expected = (0.0 + 0.5 + np.log(2.0)) / 2
    assert float(laplace_nll(disparity, log_scale, target, mask)) == pytest.approx(expected)


def test_photometric_error_is_zero_at_the_true_disparity_and_not_elsewhere():
    torch.manual_seed(0)
    left = torch.rand(1, 3, 16, 48)
    right = torch.roll(left, shifts=-4, dims=3)  # right(x) = left(x + 4): disparity 4 px
    mask = torch.ones(1, 1, 16, 48, dtype=torch.bool)
    true = photometric_error(torch.full((1, 1, 16, 48), 4.0), left, right, mask)
    wrong = photometric_error(torch.full((1, 1, 16, 48), 1.0), left, right, mask)
    # not exactly 0: the 3x3 SSIM windows of the first usable column reach the clamped border
    assert float(true) < 0.01 and float(wrong) > 10 * float(true)


def test_occlusion_table():
    # a near object (disparity 6) at columns 4-5 hides the background (disparity 1) left of it
    disparity = torch.tensor([[[[1.0, 1, 1, 1, 6, 6, 1, 1]]]])
    hidden = occluded_in_right_view(disparity)[0, 0, 0].tolist()
    assert hidden == [True, True, True, True, False, False, False, False]


def test_hole_shapes_hide_only_measured_pixels_and_keep_enough():
    disparity, valid, _ = plane(48, 96)
    _, donor, _ = plane(48, 96, seed=1)
    for seed in range(5):
        hidden = hide_like_holes(valid, donor, np.random.default_rng(seed))
        assert not (hidden & ~valid).any() and hidden.any()
        assert (valid & ~hidden).sum() >= 0.25 * valid.sum()
    assert grow_sideways(np.array([[0, 0, 1, 0, 0]], bool), 2, 1).tolist() == [
        [True, True, True, True, False]
    ]


def test_sparsification_table():
    errors = np.array([4.0, 3.0, 2.0, 1.0])
    perfect = sparsification(errors, confidence=np.array([0.1, 0.2, 0.3, 0.4]))
    assert perfect["ause_px"] == pytest.approx(0.0)
    assert perfect["hole_mae_top50_px"] == pytest.approx(1.5)
    reversed_ = sparsification(errors, confidence=np.array([0.4, 0.3, 0.2, 0.1]))
    assert reversed_["ause_px"] > 0.5 and reversed_["hole_mae_top50_px"] == pytest.approx(3.5)


def test_background_fill_takes_the_farther_side_of_each_row():
    disparity = np.array([[5, 0, 0, 2], [0, 0, 7, 0], [0, 0, 0, 0]], np.float32)
    valid = disparity > 0
    filled = fill_background(disparity, valid)
    np.testing.assert_array_equal(filled[0], [5, 2, 2, 2])
    np.testing.assert_array_equal(filled[1], [7, 7, 7, 7])  # one side only: that side
    np.testing.assert_array_equal(filled[2], [5, 7, 7, 7])  # an empty row: 2-D nearest pixel


def test_weighted_median_follows_colour_edges_and_keeps_measured_pixels():
    disparity = np.where(np.arange(32) < 16, 4.0, 12.0).astype(np.float32)[None].repeat(16, 0)
    rgb = np.where(disparity[..., None] < 8, 40, 200).repeat(3, -1).astype(np.uint8)
    valid = np.ones_like(disparity, bool)
    valid[:, 12:20] = False  # a hole across the edge: nearest splits it at column 16 too
    valid[:, 14] = True  # one stray measurement of the far side inside the near region
    disparity[:, 14] = 12.0
    filled = fill_weighted_median(disparity, valid, rgb)
    np.testing.assert_array_equal(filled[valid], disparity[valid])
    assert np.all(filled[:, 13] == 4.0)  # the colour says near, whatever the nearest pixel says


def test_weighted_median_fills_an_input_the_same_after_other_fills_and_in_threads():
    # OpenCV's filter draws from the calling thread's random generator: unseeded, each call
    # filled the same frame differently (at 6-12 % of a frame's holes, by up to 43 px) ...
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(2):
        disparity = rng.uniform(1, 30, (48, 64)).astype(np.float32)
        valid = rng.random((48, 64)) > 0.3
        rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        frames.append((np.where(valid, disparity, 0).astype(np.float32), valid, rgb))
    first = fill_weighted_median(*frames[0])
    second = fill_weighted_median(*frames[1])
    np.testing.assert_array_equal(fill_weighted_median(*frames[0]), first)
    # ... and run in two threads at once it corrupted memory (a crash, or other values)
    with ThreadPoolExecutor(4) as pool:
        filled = list(pool.map(lambda i: fill_weighted_median(*frames[i % 2]), range(32)))
    for i, fill in enumerate(filled):
        np.testing.assert_array_equal(fill, (first, second)[i % 2])


@pytest.mark.parametrize("supervision", ["ground_truth", "hidden_measurements"])
def test_training_writes_a_guided_checkpoint_with_its_best_epoch(
    prepared_tree, tmp_path, supervision
):
    prepared, gen0, _ = prepared_tree
    config = TrainConfig(2, 2, 0.003, "laplace", 0, 1.0, schedule="one_cycle")
    log = train_guided_filler(
        prepared,
        gen0,
        tmp_path / "guided.pt",
        supervision=supervision,
        config=config,
        base_width=4,
        depth=2,
        separable=True,
        photometric_weight=0.1,
        residual_fraction=0.25,
        params={"guided": {"epochs": 2}},
        log_path=tmp_path / "log.tsv",
    )
    assert [row["epoch"] for row in log] == [1, 2]
    assert all(np.isfinite(row["val_hole_mae_px"]) for row in log)
    loaded = load_checkpoint(tmp_path / "guided.pt", GUIDED_KIND)
    assert loaded.extra["supervision"] == supervision
    best = min(log, key=lambda row: row["val_loss"])
    assert loaded.extra["best_epoch"] == best["epoch"]
    header = (tmp_path / "log.tsv").read_text().splitlines()[0].split("\t")
    assert header == ["epoch", "train_loss", "val_loss", "train_hole_mae_px", "val_hole_mae_px"]


def test_validation_frames_hide_the_same_pixels_every_time(prepared_tree):
    prepared, gen0, _ = prepared_tree
    frames = [f for f in read_frame_index(prepared / "frames.csv") if f.split == "train"]
    dataset = GuidedDataset(
        frames, prepared, measured_root=gen0, supervision="hidden_measurements", fixed_hiding=True
    )
    first, second = dataset[1], dataset[1]
    assert torch.equal(first["valid"], second["valid"]) and first["valid"].any()
    assert {"holes", "left", "right", "scale"} <= set(first)


def test_ground_truth_supervision_without_ground_truth_is_refused(prepared_tree, tmp_path):
    prepared, gen0, _ = prepared_tree
    for path in sorted((prepared / "disparity_gt").rglob("*.png")):
        path.unlink()
    (prepared / "disparity_gt").rename(tmp_path / "moved")
    with pytest.raises(DepthloopError, match="disparity_gt: missing"):
        train_guided_filler(
            prepared,
            gen0,
            tmp_path / "guided.pt",
            supervision="ground_truth",
            config=TrainConfig(1, 2, 0.003, "laplace", 0, 1.0),
            base_width=4,
            depth=2,
            separable=True,
            photometric_weight=0.0,
            residual_fraction=0.25,
            params={},
        )


def test_objective_logs_the_hole_error_in_pixels():
    x = torch.zeros(1, GUIDED_CHANNELS, 2, 2)
    x[:, CANDIDATE_CHANNEL : CANDIDATE_CHANNEL + len(CANDIDATES)] = 1.0  # 1 frame unit
    batch = {
        "x": x,
        "y": torch.full((1, 1, 2, 2), 1.5),
        "valid": torch.tensor([[[[True, False], [False, False]]]]),
        "scale": torch.full((1, 1, 1, 1), 4.0),
    }
    scores = GuidedObjective(0.25).scores(torch.zeros(1, GUIDED_OUTPUTS, 2, 2), batch)
    assert scores == [pytest.approx(2.0)]  # |1 - 1.5| frame units x 4 px
