"""``depthloop fill --cluster``: a tree filled by a local Dask cluster of two worker processes
(or of one worker with two threads) is byte for byte the local fill, and keeps the local
fill's guarantees."""

from __future__ import annotations

# the cluster extra is in requirements-dev.lock, which the test install uses: never skipped
import distributed
import pytest

from depthloop.io.cityscapes import Frame, frame_path, write_png
from tests.helpers import run_cli as run
from tests.helpers import (
    tiny_confidence_table,
    tiny_frame_arrays,
    tiny_guided_checkpoint,
    tree_files,
)

FRAMES = [Frame("test", "lindau", 0, n) for n in range(4)] + [Frame("val", "ulm", 1, 2)]


# the tests of the module's cluster share one worker, so it starts once
SHARED_CLUSTER = pytest.mark.xdist_group("cluster")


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


@SHARED_CLUSTER
@pytest.mark.parametrize("method", ["guided", "background"])
def test_cluster_fill_is_the_local_fill_byte_for_byte(cluster, tmp_path, method):
    tree = write_tree(tmp_path / "tree")
    options = ["--method", method]
    if method == "guided":
        options += ["--model", tiny_guided_checkpoint(tmp_path / "g.pt")]
        options += ["--confidence-table", tiny_confidence_table(tmp_path / "table.json")]
    for name, where in (("local", []), ("remote", ["--cluster", cluster])):
        confidence = ["--confidence", tmp_path / f"{name}_conf"] if method == "guided" else []
        assert run(["fill", tree, tmp_path / name, *options, *confidence, *where]) == 0
    assert tree_files(tmp_path / "remote") == tree_files(tmp_path / "local") != {}
    assert tree_files(tmp_path / "remote_conf") == tree_files(tmp_path / "local_conf")


@pytest.mark.parametrize("method", ["guided", "weighted_median"])
def test_a_worker_of_two_threads_fills_as_the_local_fill_does(tmp_path, method):
    # two frames at once in one process: the guided filler's first ONNX traces ran together
    # (and failed), OpenCV's weighted median filter corrupted memory (the worker crashed)
    tree = write_tree(tmp_path / "tree")
    options = ["--method", method]
    if method == "guided":
        options += ["--model", tiny_guided_checkpoint(tmp_path / "g.pt")]
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as local:
        for name, where in (("local", []), ("remote", ["--cluster", local.scheduler_address])):
            assert run(["fill", tree, tmp_path / name, *options, *where]) == 0
    assert tree_files(tmp_path / "remote") == tree_files(tmp_path / "local") != {}


@SHARED_CLUSTER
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


@SHARED_CLUSTER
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
    import depthloop.command.cluster

    monkeypatch.setattr(depthloop.command.cluster, "CONNECT_TIMEOUT_S", 2)
    tree = write_tree(tmp_path / "tree", FRAMES[:1])
    assert run(["fill", tree, tmp_path / "out", "--cluster", "tcp://127.0.0.1:9"]) == 2
    assert "no Dask scheduler there" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@SHARED_CLUSTER
def test_cluster_fill_of_middlebury_scenes_is_the_local_fill_byte_for_byte(cluster, tmp_path):
    import numpy as np

    from depthloop.io.cityscapes import decode_disparity
    from depthloop.io.pfm import encode_pfm

    for seed in range(3):
        rgb, measured, _ = tiny_frame_arrays(seed, 64, 32)
        disparity, valid = decode_disparity(measured)
        scene = tmp_path / "scenes" / f"Scene{seed}"
        write_png(scene / "im0.png", rgb)
        (scene / "disp0.pfm").write_bytes(encode_pfm(np.where(valid, disparity, np.inf)))
    for name, where in (("local", []), ("remote", ["--cluster", cluster])):
        run_options = ["--method", "background", *where]
        assert run(["fill", tmp_path / "scenes", tmp_path / name, *run_options]) == 0
    local = {
        p.relative_to(tmp_path / "local"): p.read_bytes()
        for p in (tmp_path / "local").rglob("*.pfm")
    }
    remote = {
        p.relative_to(tmp_path / "remote"): p.read_bytes()
        for p in (tmp_path / "remote").rglob("*.pfm")
    }
    assert len(local) == 3 and remote == local
