"""The loop's stages on a tiny tree: prepare, then predict and fill (Algorithm 1 keeps every
measured pixel exact)."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.io.cityscapes import frame_path, read_disparity, read_frame_index
from depthloop.pipeline.fill import fill_generation as fill
from depthloop.pipeline.predict import predict_generation as predict
from tests.helpers import tiny_loop_checkpoint


def test_prepare_writes_model_resolution_and_stats(prepared_tree):
    prepared, gen0, metrics = prepared_tree
    frames = read_frame_index(prepared / "frames.csv")
    assert metrics["frames"] == {"train": 4, "val": 2, "test": 2}
    assert 0.4 < metrics["invalid_fraction"] < 0.6  # the fixture hides about half the pixels
    assert metrics["sgbm_mae_px"] == pytest.approx(0.08, abs=0.03)  # fixture noise sigma 0.1
    assert read_disparity(frame_path(gen0, "disparity", frames[0])).shape == (16, 32)
    assert frame_path(prepared, "disparity_gt", frames[0]).exists()


def test_predict_then_fill_is_algorithm_1(prepared_tree, tmp_path):
    prepared, gen0, _ = prepared_tree
    model = tiny_loop_checkpoint(tmp_path / "unet.pt")
    predict(model, prepared, tmp_path / "pred", batch_size=3, workers=1)
    metrics = fill(gen0, tmp_path / "pred", gen0, prepared, tmp_path / "gen_1")
    for frame in read_frame_index(prepared / "frames.csv"):
        measured = read_disparity(frame_path(gen0, "disparity", frame))
        predicted = read_disparity(frame_path(tmp_path / "pred", "disparity", frame))
        filled = read_disparity(frame_path(tmp_path / "gen_1", "disparity", frame))
        np.testing.assert_array_equal(filled[measured > 0], measured[measured > 0])
        holes = measured == 0
        np.testing.assert_array_equal(filled[holes], predicted[holes])
    assert metrics["frames"] == 2
    assert 0.0 <= metrics["corrected_pixels"] <= 100.0
    assert np.isfinite(metrics["hole_mae_px"])
