"""The learned guided filler as a ``depthloop.fill.filler.Filler``.

It runs at the frame's own size (its network in ``runtime``: ``depthloop.fill.runtime``), its
left-border band matched again when it is given the right view. With ``table`` (the classical
fills' confidence table) its confidence is calibrated by it, or with ``gated`` the filler keeps
the default fill's value wherever that table expects it to err less (``depthloop.learned.gated``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from depthloop.errors import DepthloopError
from depthloop.fill.confidence import ConfidenceTable
from depthloop.fill.filler import FilledFrame, Filler
from depthloop.fill.runtime import NetworkRunner
from depthloop.learned.gated import table_finish, table_prepare
from depthloop.learned.guided import guided_finish, guided_prepare
from depthloop.network.checkpoint import GUIDED_KIND, LoadedModel


def guided_filler(
    loaded: LoadedModel,
    device: torch.device,
    runtime: str = "auto",
    table: ConfidenceTable | None = None,
    gated: bool = False,
) -> Filler:
    """The filler of a loaded guided checkpoint; ``table`` calibrates its confidence, and with
    ``gated`` gates it by the default fill's expected error (the gate reads the table)."""
    if loaded.kind != GUIDED_KIND:
        raise DepthloopError(f"a {loaded.kind} checkpoint is not a guided filler")
    network = NetworkRunner(loaded.model, device, runtime)

    def framed(finish, *args) -> Callable[..., FilledFrame]:
        """``finish(*args, *prepared)`` -> (codes, confidence), as the filler's ``FilledFrame``."""
        return lambda *prepared: FilledFrame(*finish(*args, *prepared))

    if table is not None:
        return Filler(
            "gated" if gated else "guided",
            needs_rgb=True,
            gives_confidence=True,
            run=framed(table_finish, loaded, network, table, gated),
            prepare=table_prepare,
            reads_right=True,
        )
    if gated:
        raise DepthloopError("the gate reads the default fill's expected error: pass its table")
    return Filler(
        "guided",
        needs_rgb=True,
        gives_confidence=True,
        run=framed(guided_finish, loaded, network),
        prepare=guided_prepare,
        reads_right=True,
    )
