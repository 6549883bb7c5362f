"""depthloop adapt in its own process: an interrupt leaves the last good checkpoint, whole."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from depthloop.io.outputs import TMP_PREFIX
from depthloop.network.checkpoint import GUIDED_KIND, load_checkpoint
from tests.helpers import ROOT, tiny_guided_checkpoint, write_tiny_tree

WAIT_S = 120  # the first epoch of a tiny tree takes a few seconds on one core
# far more epochs than can run before the signal: the run is always cut short
ARGV = ["--epochs", "500", "--steps-per-epoch", "2"]


class Adapt:
    """``depthloop adapt TREE MODEL ARGV EXTRA`` in its own process, its output in a log."""

    def __init__(self, tree: Path, model: Path, log: Path, *extra: str) -> None:
        env = os.environ | {"OMP_NUM_THREADS": "1"}
        argv = ["adapt", str(tree), str(model), *ARGV, *extra]
        self.log = log
        with open(log, "w") as out:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "depthloop", *argv],
                cwd=ROOT,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )

    @property
    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_for(self, ready) -> None:
        """Until ``ready()`` holds, while the process runs."""
        deadline = time.monotonic() + WAIT_S
        while not ready():
            assert self.process.poll() is None, self.output
            assert time.monotonic() < deadline, self.output
            time.sleep(0.2)

    def stop(self, signum: int) -> int:
        self.process.send_signal(signum)
        return self.process.wait(WAIT_S)


def temporaries(folder: Path) -> list[str]:
    return [path.name for path in folder.iterdir() if path.name.startswith(TMP_PREFIX)]


@pytest.fixture
def tree(tmp_path) -> Path:
    root = tmp_path / "tree"
    write_tiny_tree(root, {"train": 2}, with_ground_truth=False)
    return root


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupt_leaves_the_last_epochs_checkpoint(tmp_path, tree, signum, code):
    start_from = tiny_guided_checkpoint(tmp_path / "start.pt")
    model = tmp_path / "out" / "adapted.pt"
    run = Adapt(tree, model, tmp_path / "adapt.log", "--from", str(start_from))
    run.wait_for(model.exists)  # the first epoch's checkpoint
    time.sleep(1.0)  # into a later epoch, or into the write of one
    assert run.stop(signum) == code, run.output
    assert "Traceback" not in run.output, run.output
    assert f"interrupted by {signal.Signals(signum).name}" in run.output.splitlines()[-1]
    loaded = load_checkpoint(model, GUIDED_KIND)  # complete: loads and checks every value
    assert loaded.extra["best_epoch"] >= 1
    assert temporaries(model.parent) == []


def test_an_interrupt_before_the_first_epoch_keeps_the_old_model(tmp_path, tree):
    old = tiny_guided_checkpoint(tmp_path / "adapted.pt")
    before = old.read_bytes()
    # an epoch of 1000 steps: the signal comes long before its checkpoint
    run = Adapt(tree, old, tmp_path / "adapt.log", "--overwrite", "--steps-per-epoch", "1000")
    run.wait_for(lambda: "epoch 1/500" in run.output)  # training, before its first checkpoint
    assert run.stop(signal.SIGTERM) == 143, run.output
    assert old.read_bytes() == before
    assert temporaries(tmp_path) == []
