"""One interface for every way of filling a frame's holes: ``Filler.fill(...)``.

A filler takes a disparity map of any resolution as Cityscapes uint16 codes (``0`` a hole) and,
when it reads them, the left and right RGB images of the same size; it returns the filled codes
with every measured pixel bit-exact, and a per-pixel confidence when the method gives one (a
classical fill given a confidence table, ``depthloop.fill.confidence``).
``classical_filler`` names a classical fill, ``network_filler`` runs one of the paper's
networks; ``depthloop.command.fillers.load_filler`` builds either (or the learned guided
filler) from a name or a checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from depthloop.errors import DepthloopError
from depthloop.fill.classical import MAP_ALONE_FILLS, RGB_GUIDED_FILLS, fill_background
from depthloop.fill.confidence import (
    ConfidenceTable,
    HoleFeatures,
    confidence_from_scale,
    hole_features,
)
from depthloop.fill.inference import fill_native, needs_rgb
from depthloop.fill.stereo import (
    STEREO_COMPLETIONS,
    STEREO_FILLS,
    remeasure_band,
    views_disagree,
)
from depthloop.io.cityscapes import decode_disparity, encode_disparity
from depthloop.network.checkpoint import (
    COMPLETION_KIND,
    LOOP_KIND,
    LoadedModel,
)

PAPER_KINDS = (COMPLETION_KIND, LOOP_KIND)  # the checkpoints ``network_filler`` runs
CLASSICAL_FILLS = (
    *MAP_ALONE_FILLS,
    *RGB_GUIDED_FILLS,
    *STEREO_FILLS,
)  # ``classical_filler``'s names
CONFIDENCE_MAX_CODE = 65535  # confidence PNG: uint16 code = round(confidence * 65535)
# what a stereo fill falls back to where its views disagree: the best fill of the map alone
FALLBACK_FILL = "background"


@dataclass(frozen=True)
class FilledFrame:
    """A filled disparity map and, where the filler gives one, its per-pixel confidence.

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> codes = np.array([[257, 0, 513]], np.uint16)  # 1 px, a hole, 2 px
        >>> depthloop.classical_filler("background").fill(codes)  # the farther neighbour's
        FilledFrame(disparity=array([[257, 257, 513]], dtype=uint16), confidence=None, notes=())
    """

    disparity: np.ndarray  # uint16 codes (H, W); measured pixels exactly as in the input
    # float32 (H, W) in (0, 1]: 1 / (1 + b), b the expected |error| in px; 1 at measured pixels
    confidence: np.ndarray | None = None
    # what the command says about this frame, one warning line each (e.g. that its right view
    # was not trusted and the frame was filled from the map alone)
    notes: tuple[str, ...] = ()


def encode_confidence(confidence: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] -> uint16 PNG codes (65535 = 1, a measured pixel)."""
    return np.round(np.clip(confidence, 0, 1) * CONFIDENCE_MAX_CODE).astype(np.uint16)


def decode_confidence(codes: np.ndarray) -> np.ndarray:
    """uint16 confidence PNG codes -> float32 confidence in [0, 1]."""
    return codes.astype(np.float32) / np.float32(CONFIDENCE_MAX_CODE)


class NoMeasuredPixel(DepthloopError):
    """A disparity map with no measured pixel: no filler has anything to fill from."""


@dataclass(frozen=True)
class Filler:
    """A way of filling holes at the input's native resolution.

    ``fill(codes, rgb, right)`` checks the inputs and returns a ``FilledFrame``. Its two halves,
    ``start`` (the checks and the ``prepare`` step) and ``finish`` (``run`` on what ``start``
    returned), let a tree's next frame be prepared in another thread while this one runs the
    network. ``run`` always returns a ``FilledFrame``: its ``confidence`` is None unless
    ``gives_confidence``.

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> filler = depthloop.classical_filler("background")
        >>> codes = depthloop.encode_disparity(np.float32([[8, 0, 0, 5]]), np.bool_([[1, 0, 0, 1]]))
        >>> filler.name, filler.needs_rgb, filler.gives_confidence
        ('background', False, False)
        >>> filled = filler.finish(filler.start(codes))  # the two halves of fill(codes)
        >>> depthloop.decode_disparity(filled.disparity)[0].tolist(), filled.confidence
        ([[8.0, 5.0, 5.0, 5.0]], None)
    """

    name: str
    needs_rgb: bool  # whether ``fill`` needs the left RGB image
    gives_confidence: bool
    run: Callable[..., FilledFrame]  # ``prepare``'s output (or the frame's images) -> the fill
    prepare: Callable[..., tuple] | None = None  # (codes, rgb[, right]) -> ``run``'s arguments
    needs_right: bool = False  # whether ``fill`` needs the right RGB image too
    reads_right: bool = False  # whether ``fill`` uses the right RGB image when it is given

    def start(
        self, disparity: np.ndarray, rgb: np.ndarray | None = None, right: np.ndarray | None = None
    ) -> tuple:
        """Check the inputs and do the ``prepare`` step: what ``finish`` takes."""
        if disparity.dtype != np.uint16 or disparity.ndim != 2:
            raise DepthloopError(
                f"expected uint16 disparity codes (H, W), found {disparity.dtype} "
                f"{disparity.shape}; read the map with depthloop.read_disparity"
            )
        if not (disparity > 0).any():
            raise NoMeasuredPixel("the disparity map has no measured pixel: nothing to fill from")
        if self.needs_rgb and rgb is None:
            raise DepthloopError(f"the {self.name} filler reads the left RGB image; pass rgb")
        if self.needs_right and right is None:
            raise DepthloopError(f"the {self.name} filler reads the right RGB image; pass right")
        for view, image in (("RGB", rgb), ("right RGB", right)):
            if image is not None and image.shape[:2] != disparity.shape:
                raise DepthloopError(
                    f"{view} {image.shape[1]}x{image.shape[0]} and disparity "
                    f"{disparity.shape[1]}x{disparity.shape[0]} differ in size"
                )
        inputs: tuple = (disparity, rgb if self.needs_rgb else None)
        if self.needs_right or self.reads_right:
            inputs = (*inputs, right)
        return inputs if self.prepare is None else self.prepare(*inputs)

    def finish(self, prepared: tuple) -> FilledFrame:
        """The filled frame from what ``start`` returned."""
        return self.run(*prepared)

    def fill(
        self, disparity: np.ndarray, rgb: np.ndarray | None = None, right: np.ndarray | None = None
    ) -> FilledFrame:
        """Fill the holes of ``disparity`` (uint16 codes); ``rgb`` and ``right`` are the left
        and right images, if read."""
        return self.finish(self.start(disparity, rgb, right))


def network_filler(loaded: LoadedModel, device: torch.device, resize: str = "nearest") -> Filler:
    """The filler of one of the paper's networks (a loop or completion checkpoint), run at its
    input size: the disparity resized by ``resize``, the output rescaled to the frame's. They
    give no confidence; the learned guided filler is ``depthloop.learned.filler``."""
    if loaded.kind not in PAPER_KINDS:
        raise DepthloopError(
            f"a {loaded.kind} checkpoint is not one of the paper's networks ({PAPER_KINDS})"
        )
    name = "completion" if loaded.kind == COMPLETION_KIND else "loop"
    return Filler(
        name,
        needs_rgb=needs_rgb(loaded),
        gives_confidence=False,
        run=lambda codes, rgb: FilledFrame(fill_native(loaded, codes, rgb, device, resize)),
    )


class ClassicalParts(NamedTuple):
    """A classical fill with what its confidence reads (``classical_parts``)."""

    filled: np.ndarray  # float32 px
    features: HoleFeatures  # ``hole_features`` of the map the fill completes
    remeasured: np.ndarray | None  # bool: matched again from the right view; None: map alone
    nearby_surface: np.ndarray | None  # bool: took another surface nearby; None: map alone
    # why a stereo fill filled from the map alone (``views_disagree``); None: as named
    distrusted: str | None = None


def classical_parts(
    name: str,
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray | None,
    right: np.ndarray | None,
) -> ClassicalParts:
    """The classical fill ``name`` of ``disparity`` / ``valid`` (float32 px, bool) with what its
    confidence reads; a stereo fill whose views disagree (``views_disagree``) is the background
    fill of the map alone, and says why."""
    if name in STEREO_FILLS:
        assert rgb is not None and right is not None, f"{name} reads both views"
        distrusted = views_disagree(disparity, valid, rgb, right)
        if distrusted is not None:
            filled = fill_background(disparity, valid)
            return ClassicalParts(filled, hole_features(disparity, valid), None, None, distrusted)
        # the band matched again, then the fill of the rest: its confidence bins the holes of
        # the re-measured map
        remeasured, remeasured_valid = remeasure_band(disparity, valid, rgb, right)
        filled, seen = STEREO_COMPLETIONS[name](remeasured, remeasured_valid, rgb, right)
        features = hole_features(remeasured, remeasured_valid)
        return ClassicalParts(filled, features, remeasured_valid & ~valid, seen)
    filled = classical_fill(name, disparity, valid, rgb, right)
    return ClassicalParts(filled, hole_features(disparity, valid), None, None)


def classical_fill(
    name: str,
    disparity: np.ndarray,
    valid: np.ndarray,
    rgb: np.ndarray | None,
    right: np.ndarray | None,
) -> np.ndarray:
    """The classical fill ``name`` of ``disparity`` / ``valid`` (float32 px, bool): float32 px."""
    if name in STEREO_FILLS:
        assert rgb is not None and right is not None, f"{name} reads both views"
        return STEREO_FILLS[name](disparity, valid, rgb, right)
    if name in RGB_GUIDED_FILLS:
        assert rgb is not None, f"{name} reads the RGB image"
        return RGB_GUIDED_FILLS[name](disparity, valid, rgb)
    return MAP_ALONE_FILLS[name](disparity, valid)


def _confident_classical(name: str, table: ConfidenceTable) -> Callable[..., FilledFrame]:
    """``run`` of the classical fill ``name`` with its confidence from ``table``."""

    def run(
        codes: np.ndarray, rgb: np.ndarray | None = None, right: np.ndarray | None = None
    ) -> FilledFrame:
        disparity, valid = decode_disparity(codes)
        parts = classical_parts(name, disparity, valid, rgb, right)
        # a stereo fill of the map alone states the background fill's errors, where the table
        # holds them
        fitted = name
        if parts.distrusted is not None and FALLBACK_FILL in table.fills:
            fitted = FALLBACK_FILL
        expected = table.expected_error(
            fitted, parts.features, parts.remeasured, parts.nearby_surface
        )
        confidence = np.where(valid, np.float32(1.0), confidence_from_scale(expected))
        notes = () if parts.distrusted is None else (parts.distrusted,)
        return FilledFrame(encode_disparity(parts.filled), confidence.astype(np.float32), notes)

    return run


def classical_filler(name: str, confidence_table: ConfidenceTable | None = None) -> Filler:
    """A classical fill by name (``CLASSICAL_FILLS``), on codes, as a ``Filler``.

    The fills of the map alone read only the codes; ``weighted_median`` reads the left view
    too; ``stereo_background`` (``depthloop fill``'s default) reads both views: it matches the
    left-border band again from the right view, then fills every other hole from the farther
    of its row neighbours, checking each choice against the right view. A pair whose views
    disagree (swapped, another frame's: ``views_disagree``) is filled from the map alone with
    the ``background`` fill, and the ``FilledFrame``'s ``notes`` say why.

    Args:
        name: one of ``CLASSICAL_FILLS``: the map alone (``nearest``, ``inpaint_telea``,
            ``inpaint_ns``, ``ip_basic``, ``background``, ``background_columns``,
            ``row_interpolation``), the left view (``weighted_median``) or both views
            (``stereo_background``).
        confidence_table: a ``ConfidenceTable`` (``load_confidence_table``) holding ``name``:
            the filler then gives its confidence too, ``1 / (1 + b)`` per pixel with ``b`` the
            table's expected absolute error (px) at each hole, 1 at measured pixels.

    Returns:
        A ``Filler``: ``fill(codes, rgb, right)`` on uint16 Cityscapes codes (H, W), 0 a hole,
        and uint8 RGB views (H, W, 3) where it reads them (``needs_rgb``, ``needs_right``)
        gives a ``FilledFrame`` of the same size: every measured pixel bit-exact, the holes
        filled, and with a table a float32 (H, W) ``confidence`` in (0, 1].

    Raises:
        DepthloopError: ``name`` is not a classical fill. (``fill`` raises it too, for codes
            that are not uint16 (H, W), a map with no measured pixel, a view it needs that is
            missing, or views of another size.)

    Example:
        >>> import numpy as np
        >>> import depthloop
        >>> rng = np.random.default_rng(0)
        >>> left = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)  # a textured plane...
        >>> right = np.roll(left, -2, axis=1)  # ...2 px away: right column x - 2 is left's x
        >>> codes = depthloop.encode_disparity(np.full((32, 48), 2.0), rng.random((32, 48)) < 0.5)
        >>> default = depthloop.classical_filler("stereo_background")
        >>> filled = default.fill(codes, left, right)
        >>> bool((filled.disparity > 0).all()), filled.confidence, filled.notes
        (True, None, ())
        >>> np.array_equal(filled.disparity[codes > 0], codes[codes > 0])  # measured: bit-exact
        True
        >>> len(default.fill(codes, right, left).notes)  # views swapped: from the map alone
        1
    """
    if name not in CLASSICAL_FILLS:
        raise DepthloopError(f"no classical fill {name!r}; choose one of {CLASSICAL_FILLS}")
    if confidence_table is not None:
        return Filler(
            name,
            needs_rgb=name in STEREO_FILLS or name in RGB_GUIDED_FILLS,
            gives_confidence=True,
            run=_confident_classical(name, confidence_table),
            needs_right=name in STEREO_FILLS,
        )
    if name in STEREO_FILLS:
        # ``STEREO_FILLS[name]`` in two halves: the views checked and the band matched again
        # (in a tree, in a thread of its own beside the reading of the next frame), then the
        # fill of the rest; a pair whose views disagree is filled from the map alone
        complete = STEREO_COMPLETIONS[name]

        def remeasure(codes: np.ndarray, rgb: np.ndarray, right: np.ndarray) -> tuple:
            disparity, valid = decode_disparity(codes)
            distrusted = views_disagree(disparity, valid, rgb, right)
            if distrusted is not None:
                return disparity, valid, rgb, right, distrusted
            return (*remeasure_band(disparity, valid, rgb, right), rgb, right, None)

        def run_stereo(
            disparity: np.ndarray,
            valid: np.ndarray,
            rgb: np.ndarray,
            right: np.ndarray,
            distrusted: str | None,
        ) -> FilledFrame:
            if distrusted is not None:
                filled = encode_disparity(fill_background(disparity, valid))
                return FilledFrame(filled, notes=(distrusted,))
            return FilledFrame(encode_disparity(complete(disparity, valid, rgb, right)[0]))

        return Filler(
            name, True, gives_confidence=False, run=run_stereo, prepare=remeasure, needs_right=True
        )
    if name in RGB_GUIDED_FILLS:
        guided = RGB_GUIDED_FILLS[name]

        def run_guided(codes: np.ndarray, rgb: np.ndarray) -> FilledFrame:
            return FilledFrame(encode_disparity(guided(*decode_disparity(codes), rgb)))

        return Filler(name, needs_rgb=True, gives_confidence=False, run=run_guided)
    if name not in MAP_ALONE_FILLS:
        raise DepthloopError(f"no classical fill {name!r}; choose one of {CLASSICAL_FILLS}")
    fill = MAP_ALONE_FILLS[name]

    def run(codes: np.ndarray, rgb: np.ndarray | None) -> FilledFrame:
        return FilledFrame(encode_disparity(fill(*decode_disparity(codes))))

    return Filler(name, needs_rgb=False, gives_confidence=False, run=run)
