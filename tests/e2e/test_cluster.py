"""``depthloop fill --cluster``: a tree filled by a local Dask cluster of two worker processes
is byte for byte the local fill, and keeps the local fill's guarantees."""

from __future__ import annotations

import pytest

from depthloop.cli import main
from depthloop.io.cityscapes import Frame, frame_path, write_png
from tests.helpers import tiny_frame_arrays

distributed = pytest.importorskip("distributed")

FRAMES = [Frame("test", "lindau", 0, n) for n in range(4)] + [Frame("val", "ulm", 1, 2)]


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as local:
        yield local.scheduler_address


def write_tree(root, frames=FRAMES, empty=()):
    for seed, frame in enumerate(frames):
        rgb, measured, _ = tiny_frame_arrays(seed, 64, 32)
        if frame in empty:
            measured[:] = 0
        write_png(frame_path(root, "leftImg8bit", frame), rgb)
        write_png(frame_path(root, "disparity", frame), measured)
    return root


def tree_files(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.png"))}


def run(argv) -> int:
    try:
        main([str(a) for a in argv])
    except SystemExit as exit_:
        return int(exit_.code)
    return 0


def tiny_guided(path):
    import torch

    from depthloop.network.checkpoint import GUIDED_KIND
    from depthloop.network.guided_encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
    from depthloop.network.unet import UNet
    from tests.helpers import save_tiny_checkpoint

    torch.manual_seed(0)
    args = {"in_channels": GUIDED_CHANNELS, "out_channels": GUIDED_OUTPUTS, "base_width": 4}
    args |= {"depth": 2, "separable": True}
    return save_tiny_checkpoint(path, UNet(**args).eval(), GUIDED_KIND, args, (32, 16), 1.0)


@pytest.mark.parametrize("method", ["guided", "background"])
def test_cluster_fill_is_the_local_fill_byte_for_byte(cluster, tmp_path, method):
    tree = write_tree(tmp_path / "tree")
    options = ["--method", method]
    if method == "guided":
        options += ["--model", tiny_guided(tmp_path / "g.pt")]
    for name, where in (("local", []), ("remote", ["--cluster", cluster])):
        confidence = ["--confidence", tmp_path / f"{name}_conf"] if method == "guided" else []
        assert run(["fill", tree, tmp_path / name, *options, *confidence, *where]) == 0
    assert tree_files(tmp_path / "remote") == tree_files(tmp_path / "local") != {}
    assert tree_files(tmp_path / "remote_conf") == tree_files(tmp_path / "local_conf")


def test_cluster_fill_reports_skipped_frames_and_refuses_what_the_local_fill_refuses(
    cluster, tmp_path, capsys
):
    tree = write_tree(tmp_path / "tree", empty=(FRAMES[1],))
    assert run(["fill", tree, tmp_path / "out", "--cluster", cluster]) == 1
    err = capsys.readouterr().err
    assert "has no measured pixel" in err and "the other 4 frame(s) were written" in err
    assert len(tree_files(tmp_path / "out")) == 4
    # an existing output is refused before any work, as the local fill refuses it
    assert run(["fill", tree, tmp_path / "out", "--cluster", cluster]) == 2
    assert "--overwrite" in capsys.readouterr().err
    # an output inside the input is refused
    assert run(["fill", tree, tree / "disparity" / "x", "--cluster", cluster]) == 2


def test_cluster_predict_is_the_local_predict_byte_for_byte(cluster, tmp_path):
    import torch

    from depthloop.network.checkpoint import LOOP_KIND
    from depthloop.network.unet import UNet
    from tests.helpers import save_tiny_checkpoint

    torch.manual_seed(0)
    args = {"in_channels": 3, "out_channels": 1, "base_width": 4, "depth": 2, "separable": False}
    loop = save_tiny_checkpoint(
        tmp_path / "u.pt", UNet(**args).eval(), LOOP_KIND, args, (32, 16), 32.0
    )
    tree = write_tree(tmp_path / "tree")
    for name, where in (("local", []), ("remote", ["--cluster", cluster])):
        assert run(["predict", tree, tmp_path / name, "--loop-model", loop, *where]) == 0
    assert tree_files(tmp_path / "remote") == tree_files(tmp_path / "local") != {}


def test_a_wrong_cluster_address_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import depthloop.pipeline.cluster

    monkeypatch.setattr(depthloop.pipeline.cluster, "CONNECT_TIMEOUT_S", 2)
    tree = write_tree(tmp_path / "tree", FRAMES[:1])
    assert run(["fill", tree, tmp_path / "out", "--cluster", "tcp://127.0.0.1:9"]) == 2
    assert "no Dask scheduler there" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
