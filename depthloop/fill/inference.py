"""Run a checkpoint's network on frames: batches at model size, or one frame at native size.

``predict_native`` / ``fill_native`` are what a user calls on a frame of any resolution: the
network runs at the checkpoint's input size, its output is resized back with disparity scaled
by the width, and Algorithm 1 copies every measured pixel back bit-exact.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from depthloop.data.dataset import FrameDataset
from depthloop.errors import FrameProblem
from depthloop.fill.algorithm1 import fill_holes
from depthloop.io.cityscapes import Frame, encode_disparity, resize_disparity, resize_rgb
from depthloop.network.checkpoint import LOOP_KIND, LoadedModel
from depthloop.network.encodings import completion_input, rgb_input

# The prediction is dense: mask-aware linear upsampling gives smooth values at native size and
# never blends a predicted hole into its neighbours.
UPSAMPLE_MODE = "linear"


def run_network(loaded: LoadedModel, batch: torch.Tensor, device: torch.device) -> np.ndarray:
    """Network output for a batch of inputs, in disparity pixels (N, H, W) float32."""
    model = loaded.model.to(device)
    x = batch.to(device)
    if device.type == "cpu":
        # channels_last runs the convolutions faster on CPU
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stub omits Module.to(memory_format=...), documented
        x = x.contiguous(memory_format=torch.channels_last)
    with (
        torch.inference_mode(),
        torch.autocast("cuda", torch.bfloat16, enabled=device.type == "cuda"),
    ):
        out = model(x).float()
    return (out[:, 0] * loaded.target_scale).cpu().numpy()


def predict_codes(
    loaded: LoadedModel,
    dataset: FrameDataset,
    batch_size: int,
    device: torch.device,
    description: str = "predict",
) -> Iterator[tuple[Frame, np.ndarray]]:
    """Yield (frame, uint16 prediction codes) for each frame; a value below 0 encodes as a hole."""
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False)
    for batch in tqdm(loader, desc=description):
        for index, disparity in zip(
            batch["index"].tolist(), run_network(loaded, batch["x"], device), strict=True
        ):
            yield dataset.frames[index], encode_disparity(disparity)


def complete(
    loaded: LoadedModel, measured: np.ndarray, rgb: np.ndarray | None, device: torch.device
) -> np.ndarray:
    """Completion network on one frame's codes; measured pixels come back bit-exact."""
    x = completion_input(measured, loaded.target_scale, rgb)[None]
    predicted = encode_disparity(run_network(loaded, torch.from_numpy(x), device)[0])
    return fill_holes(measured, predicted)


def predict_then_fill(
    loaded: LoadedModel, measured: np.ndarray, rgb: np.ndarray, device: torch.device
) -> np.ndarray:
    """The loop's way for one frame: monocular prediction, then Algorithm 1."""
    x = torch.from_numpy(rgb_input(rgb)[None])
    return fill_holes(measured, encode_disparity(run_network(loaded, x, device)[0]))


def needs_rgb(loaded: LoadedModel) -> bool:
    """Whether the network reads the RGB image (the loop model, or completion with use_rgb)."""
    return loaded.kind == LOOP_KIND or bool(loaded.extra.get("use_rgb", False))


def network_input(
    loaded: LoadedModel, codes: np.ndarray | None, rgb: np.ndarray | None, resize: str
) -> np.ndarray:
    """The float32 (C, h, w) network input at the checkpoint's input size."""
    width, height = loaded.input_size
    small_rgb = None if rgb is None else resize_rgb(rgb, width, height)
    if loaded.kind == LOOP_KIND:
        if small_rgb is None:
            raise ValueError("the loop network reads the RGB image: give rgb")
        return rgb_input(small_rgb)
    if codes is None:
        raise ValueError(f"a {loaded.kind} network reads the disparity codes: give codes")
    if codes.shape != (height, width):
        codes = resize_disparity(codes, width, height, resize)
    return completion_input(codes, loaded.target_scale, small_rgb if needs_rgb(loaded) else None)


def check_native_size(loaded: LoadedModel, width: int, height: int) -> None:
    """Refuse a frame the network would see stretched past recognition: a side shorter than
    the network's input side divided by its downsampling factor (``2 ** depth``), where every
    cell of its deepest level would see less than one pixel of the frame and disparity, which
    scales with the width, would be stretched as far; its fill would be nothing like the
    frame's measurements."""
    factor = 2 ** int(loaded.model_args.get("depth", 4))
    net_width, net_height = loaded.input_size
    least = (-(-net_width // factor), -(-net_height // factor))  # ceiling divisions
    if width < least[0] or height < least[1]:
        raise FrameProblem(
            f"the frame is {width}x{height} px: the {loaded.kind} network runs at "
            f"{net_width}x{net_height} and cannot fill a map under {least[0]}x{least[1]} px "
            "(it would be stretched past what the network saw); fill it with a classical "
            "fill, e.g. --method background"
        )


def predict_native(
    loaded: LoadedModel,
    codes: np.ndarray | None,
    rgb: np.ndarray | None,
    device: torch.device,
    resize: str = "nearest",
) -> np.ndarray:
    """The network's disparity as uint16 codes at the input's native size (values rescaled)."""
    if codes is not None:
        native_h, native_w = codes.shape
    elif rgb is not None:
        native_h, native_w = rgb.shape[:2]
    else:
        raise ValueError("predict_native needs codes or rgb: the native size is theirs")
    check_native_size(loaded, native_w, native_h)
    x = torch.from_numpy(network_input(loaded, codes, rgb, resize)[None])
    predicted = encode_disparity(run_network(loaded, x, device)[0])
    if predicted.shape == (native_h, native_w):
        return predicted
    return resize_disparity(predicted, native_w, native_h, UPSAMPLE_MODE)


def fill_native(
    loaded: LoadedModel,
    codes: np.ndarray,
    rgb: np.ndarray | None,
    device: torch.device,
    resize: str = "nearest",
) -> np.ndarray:
    """Fill the holes of native-size codes; every measured pixel is kept bit-exact."""
    return fill_holes(codes, predict_native(loaded, codes, rgb, device, resize))
