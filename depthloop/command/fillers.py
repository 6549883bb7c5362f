"""The filler of a name or a checkpoint, from plain values: what the command, the API,
``measure`` and a cluster's workers build the same filler from (``FillerOptions``).

``load_filler`` rebuilds a network filler from its checkpoint (the paper's loop or completion
network, or the learned guided filler, whose modules are imported only here and only when a
guided checkpoint is loaded: the default path never imports the learned family);
``make_filler`` adds the classical fills by name and the confidence table.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from depthloop.device import pick_device
from depthloop.errors import DepthloopError, file_error
from depthloop.fill.confidence import ConfidenceTable, load_confidence_table
from depthloop.fill.filler import Filler, classical_filler, network_filler
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    GUIDED_KIND,
    LOOP_KIND,
    load_any_checkpoint,
    mislabelled,
    network_channels,
)

FILLER_KINDS = (GUIDED_KIND, COMPLETION_KIND, LOOP_KIND)  # checkpoints ``load_filler`` accepts


def load_filler(
    path: str | Path,
    device: str = "auto",
    resize: str = "nearest",
    kind: str | None = None,
    runtime: str = "auto",
    table: ConfidenceTable | None = None,
    gated: bool = False,
) -> Filler:
    """The filler a checkpoint holds (guided, completion or loop; ``kind`` to require one).

    The paper's networks (loop, completion) run at their input size and give no confidence;
    the learned guided filler runs at the frame's own size, and its modules are imported only
    when a guided checkpoint is loaded.

    Args:
        path: a checkpoint ``depthloop`` wrote (``torch.save`` of weights and their recipe),
            read with ``torch.load(weights_only=True)``: no code in the file runs.
        device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``.
        resize: how the paper's networks resize the map to their input size (``nearest`` or
            ``linear``, mask-aware); the guided filler runs at the frame's own size.
        kind: the checkpoint kind required, or None for any of ``FILLER_KINDS``.
        runtime: runs the guided filler's network (``depthloop.fill.runtime.RUNTIMES``).
        table: the classical fills' confidence table (``load_confidence_table``): calibrates a
            guided filler's confidence.
        gated: with ``table``, the guided filler keeps the default fill's value wherever the
            table expects it to err less (a guided checkpoint only).

    Returns:
        A ``Filler``: ``fill(codes, rgb, right)`` on uint16 Cityscapes codes (H, W) and uint8
        RGB views (H, W, 3) gives a ``FilledFrame`` of the same size: measured pixels
        bit-exact, holes from the network's prediction.

    Raises:
        DepthloopError: a missing, unreadable or wrong-kind checkpoint, a bad ``resize``,
            ``gated`` for a network that is not a guided filler or without ``table``; the
            message names the checkpoint.

    Example:
        >>> import tempfile
        >>> import numpy as np
        >>> import torch
        >>> import depthloop
        >>> from depthloop.network.checkpoint import LOOP_KIND, save_checkpoint
        >>> from depthloop.network.unet import UNet
        >>> tmp = tempfile.TemporaryDirectory()
        >>> # a random tiny loop U-Net, saved as the train stage saves one (yours: models/unet_5.pt)
        >>> args = {"in_channels": 3, "out_channels": 1, "base_width": 4, "depth": 2}
        >>> args["separable"] = False
        >>> _ = torch.manual_seed(0)
        >>> save_checkpoint(f"{tmp.name}/unet.pt", UNet(**args), kind=LOOP_KIND, model_args=args,
        ...                 target_scale=32.0, input_size=(32, 16), params={})
        >>> filler = depthloop.load_filler(f"{tmp.name}/unet.pt", device="cpu")
        >>> tmp.cleanup()
        >>> filler.name, filler.needs_rgb, filler.gives_confidence
        ('loop', True, False)
        >>> codes = depthloop.encode_disparity(np.full((24, 40), 3.0), valid=np.eye(24, 40) == 0)
        >>> filled = filler.fill(codes, np.zeros((24, 40, 3), np.uint8))  # at the frame's size
        >>> filled.disparity.shape, np.array_equal(filled.disparity[codes > 0], codes[codes > 0])
        ((24, 40), True)
    """
    if resize not in ("nearest", "linear"):
        raise file_error(path, f"resize must be 'nearest' or 'linear', found {resize!r}")
    loaded = load_any_checkpoint(path, FILLER_KINDS if kind is None else (kind,))
    if gated and loaded.kind != GUIDED_KIND:
        raise file_error(path, f"holds a {loaded.kind} network; only a guided filler is gated")
    if gated and table is None:
        raise file_error(path, "gating reads the default fill's expected error: pass its table")
    if loaded.kind != GUIDED_KIND:
        return network_filler(loaded, pick_device(device), resize)  # no confidence, no table
    # the learned family, imported only for a guided checkpoint
    from depthloop.learned.encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
    from depthloop.learned.filler import guided_filler

    guided = (GUIDED_CHANNELS, GUIDED_OUTPUTS)
    if network_channels(loaded.model_args) != guided:
        raise file_error(
            path, mislabelled(GUIDED_KIND, network_channels(loaded.model_args), guided)
        )
    return guided_filler(loaded, pick_device(device), runtime, table, gated)


@dataclass(frozen=True)
class ExpectedErrors:
    """The classical fills' expected-error table a filler's confidence (or gate) reads, and
    the level it states their errors at (``depthloop.fill.level``; 1: as calibrated)."""

    table: Path  # a JSON calibrate_confidence wrote (absolute: a cluster's worker reads it too)
    level: float = 1.0


@dataclass(frozen=True)
class FillerOptions:
    """Everything ``make_filler`` builds a filler from, in plain values: the command, the API,
    measure and a cluster's workers build the same filler from the same options.

    ``name`` is a classical fill (no ``checkpoint``), or for a checkpoint the method it was
    asked as (``guided``, ``completion``, ``loop``; None: whatever network it holds), ``kind``
    the checkpoint kind it must be (None: any). ``expected``: with it a classical fill gives
    its confidence and a guided filler's is calibrated by it; ``gated`` also gates a guided
    filler by it.
    """

    name: str | None
    checkpoint: Path | None = None
    kind: str | None = None
    device: str = "auto"  # a network's: auto (CUDA when present), cpu or cuda
    resize: str = "nearest"  # how the paper's networks resize the map to their input size
    runtime: str = "auto"  # what runs the guided filler's network (fill.runtime.RUNTIMES)
    expected: ExpectedErrors | None = None
    gated: bool = False

    def at_level(self, level: float) -> FillerOptions:
        """These options with the table stating its errors at ``level``."""
        assert self.expected is not None, "a level is the level of an expected-error table"
        return dataclasses.replace(self, expected=ExpectedErrors(self.expected.table, level))

    def files(self) -> tuple[Path, ...]:
        """The files the filler reads: its checkpoint and its table, where it has them."""
        table = None if self.expected is None else self.expected.table
        return tuple(path for path in (self.checkpoint, table) if path is not None)

    def for_workers(self, device: str) -> FillerOptions:
        """These options as a cluster's workers get them: the paths absolute and resolved, and
        ``device`` for ``auto`` (the device ``auto`` stands for here)."""
        expected = self.expected
        if expected is not None:
            expected = ExpectedErrors(expected.table.resolve(), expected.level)
        checkpoint = None if self.checkpoint is None else self.checkpoint.resolve()
        chosen = device if self.device == "auto" else self.device
        return dataclasses.replace(self, checkpoint=checkpoint, expected=expected, device=chosen)


def make_filler(options: FillerOptions) -> Filler:
    """The filler ``options`` name: a classical fill (no checkpoint; with ``expected`` it gives
    its confidence), or ``load_filler`` of the checkpoint (a guided one's confidence calibrated
    by ``expected``, or with ``gated`` gated by it), the table stating its errors at
    ``expected.level``.

    Raises:
        DepthloopError: a table without the entries the filler reads, a gate without a table,
            and what ``load_filler`` and ``classical_filler`` refuse.
    """
    checkpoint = options.checkpoint
    run = (options.device, options.resize, options.kind, options.runtime)
    if options.expected is None:
        if options.gated:
            raise DepthloopError("gating reads the default fill's expected error: pass its table")
        if checkpoint is None:
            assert options.name is not None, "a classical fill is named"
            return classical_filler(options.name)
        return load_filler(checkpoint, *run)
    path = options.expected.table
    table = load_confidence_table(path).at_level(options.expected.level)
    if checkpoint is None:
        needed = [str(options.name)]  # a classical fill reads its own entry
    else:
        from depthloop.learned.gated import GATE_DEFAULT  # a guided filler: the default's

        needed = list(GATE_DEFAULT.values())
    missing = [fill for fill in needed if fill not in table.fills]
    if missing:
        raise file_error(
            path,
            f"holds no entry for the {' and '.join(missing)} fill; run dvc repro "
            "calibrate_confidence",
        )
    if checkpoint is not None:
        return load_filler(checkpoint, *run, table, options.gated)
    assert options.name is not None, "a classical fill is named"
    return classical_filler(options.name, table)
