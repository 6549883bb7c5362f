"""Data-parallel training: 2 CPU ranks under torchrun (gloo) learn what one process learns."""

from __future__ import annotations

import textwrap

import pytest
import torch

from depthloop.network.checkpoint import LOOP_KIND as KIND
from depthloop.network.checkpoint import load_checkpoint
from depthloop.pipeline.prepare import prepare
from tests.helpers import ROOT, SHRUNK, run, shrunk_project, write_tiny_tree

GLOBAL_BATCH = 4  # 2 frames per rank with 2 ranks
TRAIN_FRAMES = 8  # a multiple of the global batch: DistributedSampler pads nothing
EPOCHS = 2
# Two ranks sum their gradients in another order than one process does, so the weights agree
# to rounding, not bit for bit: 2e-7 measured after Adam's 4 steps, 1e-5 leaves a 50x margin.
WEIGHT_ATOL = 1e-5
LR = 1e-2

# Trains the tiny U-Net with the project's train_model, in one process or as one torchrun rank.
# BatchNorm is swapped for GroupNorm: on CPU each rank's BatchNorm normalises its own half batch
# (SyncBatchNorm needs CUDA), which is a real difference from one process and would hide what
# this test checks, the sampling (same frames per global batch) and DDP's gradient averaging.
# GroupNorm normalises each frame on its own, so the split of a batch does not change it.
DRIVER = textwrap.dedent(
    """
    import sys
    from pathlib import Path

    import torch
    from torch import nn

    from depthloop.io.cityscapes import read_frame_index
    from depthloop.data.dataset import FrameDataset
    from depthloop.training.distributed import init_process_group, is_main_process, shutdown
    from depthloop.training.trainer import TrainConfig, train_model
    from depthloop.network.unet import UNet

    prepared, target, out = map(Path, sys.argv[1:4])
    epochs, batch, lr = int(sys.argv[4]), int(sys.argv[5]), float(sys.argv[6])
    torch.set_num_threads(1)
    init_process_group()
    frames = read_frame_index(prepared / "frames.csv")
    sets = [
        FrameDataset(
            [f for f in frames if f.split == split],
            prepared,
            model_input="rgb",
            target_scale=32.0,
            target_root=target,
        )
        for split in ("train", "val")
    ]
    args = dict(in_channels=3, out_channels=1, base_width=4, depth=2, separable=False)
    torch.manual_seed(0)
    model = UNet(**args)


    def group_norm(module):
        for name, child in module.named_children():
            if isinstance(child, nn.BatchNorm2d):
                setattr(module, name, nn.GroupNorm(1, child.num_features))
            else:
                group_norm(child)


    group_norm(model)
    torch.save(model.state_dict(), out.with_suffix(".init.pt"))
    config = TrainConfig(
        epochs=epochs, batch_size=batch, lr=lr, loss="image", seed=0, target_scale=32.0,
        num_workers=0, device="cpu",
    )
    log = train_model(model, *sets, config, model_args=args)
    if is_main_process():
        torch.save(model.state_dict(), out)
        print("epochs", len(log))
    shutdown()
    """
)


@pytest.fixture(scope="module")
def tiny_prepared(tmp_path_factory):
    """8 train, 2 val, 1 test frames of 32x16 through the prepare stage."""
    base = tmp_path_factory.mktemp("ddp")
    write_tiny_tree(base / "cityscapes", {"train": TRAIN_FRAMES, "val": 2, "test": 1})
    prepared, gen0 = base / "prepared", base / "gen_0"
    prepare(
        base / "cityscapes",
        prepared,
        gen0,
        base / "panels",
        splits=["train", "val", "test"],
        width=32,
        height=16,
        resize="nearest",
        panels=0,
    )
    (base / "driver.py").write_text(DRIVER)
    return base, prepared, gen0


def train_weights(base, prepared, gen0, name: str, nproc: int) -> dict[str, torch.Tensor]:
    out = base / f"{name}.pt"
    args = [str(prepared), str(gen0), str(out), str(EPOCHS), str(GLOBAL_BATCH), str(LR)]
    if nproc == 1:
        command = ["python", str(base / "driver.py"), *args]
    else:
        command = ["torchrun", "--standalone", f"--nproc-per-node={nproc}", "--"]
        command += [str(base / "driver.py"), *args]
    result = run(command, ROOT)
    assert f"epochs {EPOCHS}" in result.stdout
    return torch.load(out, weights_only=True)


def test_two_ranks_match_one_process_with_the_same_global_batch(tiny_prepared):
    base, prepared, gen0 = tiny_prepared
    one = train_weights(base, prepared, gen0, "one", nproc=1)
    two = train_weights(base, prepared, gen0, "two", nproc=2)
    initial = torch.load(base / "one.init.pt", weights_only=True)
    assert one.keys() == two.keys()
    moved = max((one[k] - initial[k]).abs().max().item() for k in one)
    assert moved > 100 * WEIGHT_ATOL  # training moved the weights far more than the tolerance
    for name in one:
        torch.testing.assert_close(two[name], one[name], rtol=0, atol=WEIGHT_ATOL, msg=name)


def test_train_stage_with_nproc_2_relaunches_under_torchrun(tmp_path, monkeypatch):
    overrides = dict(SHRUNK)
    overrides["train"] = SHRUNK["train"] | {"nproc": 2, "batch_size": 2}
    project = shrunk_project(tmp_path / "project", overrides)
    monkeypatch.setenv("LOGLEVEL", "INFO")  # torchrun logs its launch configuration
    result = run(["dvc", "repro", "train@1"], project)
    launched = result.stdout + result.stderr
    assert "entrypoint               : stages.train" in launched
    assert "nproc_per_node           : 2" in launched
    loaded = load_checkpoint(project / "models" / "unet_1.pt", KIND)
    assert loaded.params["train"]["nproc"] == 2
    assert not (project / "models" / "resume_1.pt").exists()  # rank 0 removed it when done
    assert (project / "metrics/train/iter_1.tsv").read_text().count("\n") == 2  # header + epoch 1
