"""``prepare``: any Cityscapes root -> model-resolution RGB, cameras, generation 0, ground truth.

The embedded synthetic dataset and a real Cityscapes download take the same path from here on.
Writes ``{prepared}/leftImg8bit``, ``camera``, and ``rightImg8bit`` and ``disparity_gt`` when
the source has them (the guided filler's photometric term reads the right view), then
``frames.csv``, generation 0 as ``{gen0}/disparity``, panels and ``metrics/prepare.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from depthloop.accuracy import BAD_PIXEL_PX
from depthloop.errors import file_error
from depthloop.io.atomic import atomic_dirs
from depthloop.io.cityscapes import (
    Camera,
    Frame,
    decode_disparity,
    discover_frames,
    frame_path,
    read_disparity,
    read_rgb,
    resize_disparity,
    resize_rgb,
    write_frame_index,
    write_png,
)
from depthloop.io.panels import panel


@dataclass(frozen=True)
class PreparedFrame:
    """One frame at model resolution, and its native-resolution statistics."""

    rgb: np.ndarray
    right: np.ndarray | None  # the right view, where the source has one
    measured: np.ndarray  # uint16 codes
    ground_truth: np.ndarray | None
    camera: Camera
    native_invalid: int
    native_pixels: int
    matcher_abs_error: float  # sum over measured pixels with ground truth (native)
    matcher_bad: int
    matcher_pixels: int


def prepare_frame(
    root: Path,
    frame: Frame,
    width: int,
    height: int,
    resize: str,
    has_ground_truth: bool,
    has_right: bool = False,
) -> PreparedFrame:
    """Read one source frame, check it, resize it to the model resolution."""
    left_path = frame_path(root, "leftImg8bit", frame)
    disparity_path = frame_path(root, "disparity", frame)
    rgb = read_rgb(left_path)
    measured = read_disparity(disparity_path)
    if measured.shape != rgb.shape[:2]:
        raise file_error(
            disparity_path,
            f"size {measured.shape[1]}x{measured.shape[0]} does not match {left_path} "
            f"({rgb.shape[1]}x{rgb.shape[0]})",
        )
    camera = Camera.from_json(frame_path(root, "camera", frame))
    native_h, native_w = measured.shape
    right = None
    if has_right:
        right_path = frame_path(root, "rightImg8bit", frame)
        right = read_rgb(right_path)
        if right.shape != rgb.shape:
            raise file_error(right_path, f"size does not match {left_path}")
        right = resize_rgb(right, width, height)
    ground_truth, abs_error, bad, matched = None, 0.0, 0, 0
    if has_ground_truth:
        gt_path = frame_path(root, "disparity_gt", frame)
        gt_codes = read_disparity(gt_path)
        if gt_codes.shape != measured.shape:
            raise file_error(gt_path, f"size does not match {disparity_path}")
        measured_d, measured_valid = decode_disparity(measured)
        gt_d, gt_valid = decode_disparity(gt_codes)
        both = measured_valid & gt_valid
        error = np.abs(measured_d[both] - gt_d[both])
        abs_error, bad, matched = (
            float(error.sum()),
            int((error > BAD_PIXEL_PX).sum()),
            int(both.sum()),
        )
        ground_truth = resize_disparity(gt_codes, width, height, resize)
    return PreparedFrame(
        rgb=resize_rgb(rgb, width, height),
        right=right,
        measured=resize_disparity(measured, width, height, resize),
        ground_truth=ground_truth,
        camera=camera.scaled(width / native_w, height / native_h),
        native_invalid=int((measured == 0).sum()),
        native_pixels=measured.size,
        matcher_abs_error=abs_error,
        matcher_bad=bad,
        matcher_pixels=matched,
    )


def prepare(
    root: Path,
    prepared: Path,
    gen0: Path,
    panels_dir: Path,
    *,
    splits: list[str],
    width: int,
    height: int,
    resize: str,
    panels: int,
) -> dict:
    """Write the prepared tree and generation 0; return the metrics of ``metrics/prepare.json``."""
    has_ground_truth = (root / "disparity_gt").is_dir()
    has_right = (root / "rightImg8bit").is_dir()
    kinds: tuple[str, ...] = ("leftImg8bit", "disparity", "camera")
    kinds += ("disparity_gt",) * has_ground_truth + ("rightImg8bit",) * has_right
    frames = discover_frames(root, splits, kinds)
    rows = []
    # the three outputs committed all or none
    with atomic_dirs([prepared, gen0, panels_dir]) as (prepared_tmp, gen0_tmp, panels_tmp):
        for index, frame in enumerate(tqdm(frames, desc="prepare")):
            item = prepare_frame(root, frame, width, height, resize, has_ground_truth, has_right)
            write_png(frame_path(prepared_tmp, "leftImg8bit", frame), item.rgb)
            if item.right is not None:
                write_png(frame_path(prepared_tmp, "rightImg8bit", frame), item.right)
            write_png(frame_path(gen0_tmp, "disparity", frame), item.measured)
            camera_path = frame_path(prepared_tmp, "camera", frame)
            camera_path.parent.mkdir(parents=True, exist_ok=True)
            camera_path.write_text(json.dumps(item.camera.to_dict(), indent=2))
            maps = {"measured": item.measured}
            if item.ground_truth is not None:
                write_png(frame_path(prepared_tmp, "disparity_gt", frame), item.ground_truth)
                maps["ground truth"] = item.ground_truth
            if index < panels:
                write_png(panels_tmp / f"{frame.stem}.png", panel(item.rgb, maps))
            rows.append(
                (
                    frame.split,
                    item.native_invalid,
                    item.native_pixels,
                    int((item.measured == 0).sum()),
                    item.matcher_abs_error,
                    item.matcher_bad,
                    item.matcher_pixels,
                )
            )
        write_frame_index(prepared_tmp / "frames.csv", frames)
    return prepare_metrics(rows, splits, has_ground_truth, width * height)


def prepare_metrics(
    rows: list[tuple], splits: list[str], has_ground_truth: bool, model_pixels: int
) -> dict:
    """Frames per split, the paper's Appendix A statistic, and the matcher's error."""
    split, native_invalid, native_pixels, model_invalid, abs_error, bad, matched = map(
        np.array, zip(*rows, strict=True)
    )
    metrics = {
        "frames": {name: int((split == name).sum()) for name in splits},
        "invalid_pixels_mean": float(native_invalid.mean()),
        "invalid_fraction": float(native_invalid.sum() / native_pixels.sum()),
        "model_invalid_pixels_mean": float(model_invalid.mean()),
        "model_invalid_fraction": float(model_invalid.mean() / model_pixels),
    }
    if has_ground_truth:
        metrics["sgbm_mae_px"] = float(abs_error.sum() / max(matched.sum(), 1))
        metrics["sgbm_bad1_pct"] = float(100.0 * bad.sum() / max(matched.sum(), 1))
    return metrics
