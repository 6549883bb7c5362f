"""depthloop: monocular disparity, iterative hole filling of stereo disparity maps, completion.

The public API, importable as ``depthloop.<name>`` (each loads its module on first use, so
importing ``depthloop`` stays cheap and a DVC stage depends only on the modules it runs)::

    import depthloop

    disparity = depthloop.read_disparity("frame_disparity.png")  # uint16 codes, 0 = hole
    left = depthloop.read_rgb("frame_leftImg8bit.png")
    right = depthloop.read_rgb("frame_rightImg8bit.png")
    filled = depthloop.classical_filler("stereo_background").fill(disparity, left, right)
    depthloop.write_png("filled_disparity.png", filled.disparity)
    depthloop.fill_tree("cityscapes", "filled")  # a whole tree, as ``depthloop fill`` does
    depthloop.fill_tree("kitti/training", "filled")  # KITTI in, KITTI out (docs/formats.md)
    depthloop.measure_tree("left.png", "right.png", "disp.pfm")  # match, then fill
"""

from __future__ import annotations

from importlib import import_module

_PUBLIC = {
    # Cityscapes files: uint16 disparity codes (p = 0 a hole, else d = (p - 1) / 256 px), RGB
    "read_disparity": "depthloop.io.cityscapes",
    "read_rgb": "depthloop.io.cityscapes",
    "write_png": "depthloop.io.cityscapes",
    "encode_disparity": "depthloop.io.cityscapes",
    "decode_disparity": "depthloop.io.cityscapes",
    "Camera": "depthloop.io.cityscapes",
    # filling holes: a classical fill by name, or a network's checkpoint, at the frame's own size
    "load_filler": "depthloop.command.fillers",
    "classical_filler": "depthloop.fill.filler",
    "Filler": "depthloop.fill.filler",
    "FilledFrame": "depthloop.fill.filler",
    "fill_holes": "depthloop.fill.algorithm1",
    # the classical fills' expected-error table: their confidence, and load_filler's table
    "load_confidence_table": "depthloop.fill.confidence",
    # a tree's level against that table: table.at_level(tree_level(...).level)
    "tree_level": "depthloop.fill.level",
    # the commands as calls: a file or a whole tree, with the command's guards and atomic output
    "fill_tree": "depthloop.command.fill",
    "measure_tree": "depthloop.command.measure",
    # the other formats: a map in any of them, as the fills read it and as written back
    "read_map": "depthloop.io.formats",
    "read_calibration": "depthloop.io.formats",
    "read_pfm": "depthloop.io.pfm",
    "write_pfm": "depthloop.io.pfm",
    "read_kitti_disparity": "depthloop.io.kitti",
    "predict_tree": "depthloop.command.predict",
    "export_checkpoint": "depthloop.command.export",
    "DepthloopError": "depthloop.errors",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'depthloop' has no attribute {name!r}")
    return getattr(import_module(_PUBLIC[name]), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
