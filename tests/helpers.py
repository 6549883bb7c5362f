"""Helpers the tests share: tiny Cityscapes trees built in code (no downloads, no rendering),
tiny checkpoints, the shrunk pipeline project and stage runners. Test files import from here,
never from one another; fixtures live in conftest.py.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthloop.io.cityscapes import Camera, Frame, encode_disparity, frame_path, write_png

ROOT = Path(__file__).resolve().parents[1]  # the repository

# the layers of the code (tests/unit/test_layers.py checks the imports, test_layout_doc.py
# docs/layout.md), lowest first; each layer is a tuple of sibling groups (module name prefixes)
LAYERS: tuple[tuple[str, ...], ...] = (
    ("depthloop.errors",),
    # leaves: each imports at most depthloop.errors
    ("depthloop.params", "depthloop.accuracy", "depthloop.device"),
    ("depthloop.io",),
    # the stereo matcher and hole geometry: below the renderer, the encodings and the fills
    ("depthloop.stereo",),
    ("depthloop.network",),
    ("depthloop.data",),
    ("depthloop.fill", "depthloop.training"),
    # the learned guided family (opt in): over the fills and the training loop it extends
    ("depthloop.learned",),
    ("depthloop.evaluation",),
    ("depthloop.pipeline",),
    # the command's runtime: its arguments, fillers, frames, cluster, one module per command
    ("depthloop.command",),
    # the command line, and the package's lazy public API (depthloop/__init__.py only)
    ("depthloop.cli", "depthloop"),
    # python -m depthloop: the command
    ("depthloop.__main__",),
    ("stages", "tools"),
)

# ------------------------------------------------------------------------ tiny trees, models

TINY_WIDTH, TINY_HEIGHT = 48, 32
TINY_CAMERA = Camera(baseline=0.209, fx=53.0, fy=53.0, u0=24.0, v0=16.0)


def save_tiny_checkpoint(
    path: Path, model, kind: str, model_args: dict, input_size: tuple, target_scale: float
) -> Path:
    """Save a test model as the stages do (completion checkpoints without RGB)."""
    from depthloop.network.checkpoint import COMPLETION_KIND, GUIDED_KIND, save_checkpoint

    extra: dict[str, Any] = {"use_rgb": False} if kind == COMPLETION_KIND else {}
    if kind == GUIDED_KIND:
        extra = {"residual_fraction": 0.25}
    save_checkpoint(
        path,
        model,
        kind=kind,
        model_args=model_args,
        target_scale=target_scale,
        input_size=input_size,
        params={},
        extra=extra,
    )
    return path


def tiny_guided_checkpoint(path: Path, input_size: tuple = (32, 16)) -> Path:
    """A random tiny guided filler (seed 0), saved as train_guided saves one."""
    import torch

    from depthloop.learned.encoding import GUIDED_CHANNELS, GUIDED_OUTPUTS
    from depthloop.network.checkpoint import GUIDED_KIND
    from depthloop.network.unet import UNet

    torch.manual_seed(0)
    args: dict[str, Any] = {"in_channels": GUIDED_CHANNELS, "out_channels": GUIDED_OUTPUTS}
    args |= {"base_width": 4, "depth": 2, "separable": True}
    return save_tiny_checkpoint(path, UNet(**args).eval(), GUIDED_KIND, args, input_size, 1.0)


def tiny_confidence_table(
    path: Path,
    expected_px: float = 1.0,
    remeasured_px: float | None = 0.5,
    nearby_surface_px: float | None = None,
    hidden_mae_px: float | None = None,
) -> Path:
    """A confidence table (one bin) in which every classical fill expects ``expected_px`` of
    error at every hole, ``remeasured_px`` at a pixel matched again and ``nearby_surface_px``
    at a hole that took another surface nearby, as calibrate_confidence writes one; with
    ``hidden_mae_px`` its fills' MAE at hidden measurements (a tree's level is measured against
    it; None: every tree is at level 1)."""
    from depthloop.fill.confidence import TABLE_VERSION
    from depthloop.fill.filler import CLASSICAL_FILLS

    entry: dict[str, Any] = {"two_sided": [[expected_px]], "one_sided": [[expected_px]]}
    data = {"version": TABLE_VERSION, "distance_edges": [], "gap_edges": [], "spread_edges": []}
    entry |= {"remeasured": remeasured_px, "nearby_surface": nearby_surface_px}
    entry |= {"hidden_mae": hidden_mae_px}
    fills = dict.fromkeys(CLASSICAL_FILLS, entry)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data | {"fills": fills}))
    return path


def output_bias(model) -> Any:
    """The bias of a U-Net's output convolution (``outc``: a 1x1 convolution with a bias)."""
    bias = model.outc.bias
    assert bias is not None, "the output convolution has a bias"
    return bias


def tiny_loop_checkpoint(path: Path, seed: int = 0) -> Path:
    """A random tiny loop U-Net (RGB -> disparity) whose predictions sit around 6 px."""
    import torch

    from depthloop.network.checkpoint import LOOP_KIND, save_checkpoint
    from depthloop.network.unet import UNet

    torch.manual_seed(seed)
    args: dict[str, Any] = {"in_channels": 3, "out_channels": 1, "base_width": 4, "depth": 2}
    args["separable"] = False
    model = UNet(**args)
    with torch.no_grad():
        output_bias(model).fill_(0.2)  # predictions around 6 px: most holes get a value
    save_checkpoint(
        path,
        model,
        kind=LOOP_KIND,
        model_args=args,
        target_scale=32.0,
        input_size=(32, 16),
        params={},
    )
    return path


def run_cli(argv: list) -> int:
    """The exit code of ``depthloop`` with ``argv``, run in this process (0 when it returns)."""
    from depthloop.cli import main

    try:
        main([str(arg) for arg in argv])
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def tree_files(root: Path) -> dict[str, bytes]:
    """Every PNG under ``root`` by relative path, with its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.png"))}


def tiny_frame_arrays(seed: int, width: int = TINY_WIDTH, height: int = TINY_HEIGHT):
    """RGB, measured codes (about half holes) and ground-truth codes of a sloped plane."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    truth = 2.0 + 0.1 * ys + 0.02 * xs + seed % 3
    rgb = np.clip(
        np.stack([truth * 20, xs * 5, ys * 7], -1) + rng.normal(0, 5, (height, width, 3)), 0, 255
    ).astype(np.uint8)
    holes = rng.random((height, width)) < 0.5
    measured = encode_disparity(truth + rng.normal(0, 0.1, truth.shape), ~holes)
    return rgb, measured, encode_disparity(truth)


def tiny_right_view(rgb: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The right view of a tiny frame: the left one seen through its ground-truth disparity
    (codes), so that the pair agrees with the map (right column x - d shows left column x)."""
    import cv2

    from depthloop.io.cityscapes import decode_disparity

    disparity = decode_disparity(truth)[0]
    height, width = disparity.shape
    columns = np.arange(width, dtype=np.float32)[None].repeat(height, 0) + disparity
    rows = np.arange(height, dtype=np.float32)[:, None].repeat(width, 1)
    return cv2.remap(rgb, columns, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def write_tiny_tree(
    root: Path, counts: dict[str, int], with_right: bool = True, with_ground_truth: bool = True
) -> list[Frame]:
    """A Cityscapes tree under ``root`` with ``counts[split]`` frames per split."""
    frames = []
    for split_index, (split, count) in enumerate(counts.items()):
        for i in range(count):
            frame = Frame(split, f"city{split_index}", 0, i)
            rgb, measured, truth = tiny_frame_arrays(10 * split_index + i)
            write_png(frame_path(root, "leftImg8bit", frame), rgb)
            if with_right:
                write_png(frame_path(root, "rightImg8bit", frame), tiny_right_view(rgb, truth))
            write_png(frame_path(root, "disparity", frame), measured)
            if with_ground_truth:
                write_png(frame_path(root, "disparity_gt", frame), truth)
            path = frame_path(root, "camera", frame)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(TINY_CAMERA.to_dict()))
            frames.append(frame)
    return frames


# -------------------------------------------------------------- the shrunk pipeline, stages

LEARNED_PIPELINE = "experiments/guided/dvc.yaml"  # the learned family's own, opt in
SHRUNK = {
    "synthesize": {
        "width": 160,
        "height": 80,
        "frames": {"train": 6, "val": 2, "test": 3},
        "fx_px": 176.7,
        "max_disparity": 32,
        "workers": 1,
    },
    "prepare": {"width": 64, "height": 48, "panels": 1},
    "loop": {"iterations": {"1": {"prev": 0}, "2": {"prev": 1}}, "final": 2},
    "train": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "num_workers": 0},
    # the mix with the randomised scenes is exercised here, though params.yaml leaves it off
    "guided": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "use_randomised": True},
    "randomised": {
        "width": 64,
        "height": 48,
        "frames": {"train": 3, "val": 2},
        "workers": 1,
        "nearest_disparity_px": [4.0, 12.0],
    },
    "shifted": {
        "width": 96,
        "height": 48,
        "fx_px": 212.0,
        "max_disparity": 32,
        "frames": {"test": 3},
    },
    "predict": {"batch_size": 4},
    "completion": {"epochs": 1, "batch_size": 2, "base_width": 4, "depth": 2, "timing_frames": 1},
}


def shrunk_project(destination: Path, overrides: dict = SHRUNK) -> Path:
    """Copy the pipeline into ``destination`` as its own git + DVC repository, shrunk."""
    destination.mkdir(parents=True, exist_ok=True)
    for name in ("dvc.yaml", "params.yaml", ".dvcignore", "pyproject.toml", LEARNED_PIPELINE):
        (destination / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, destination / name)
    for package in ("stages", "depthloop"):
        shutil.copytree(
            ROOT / package, destination / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    params = yaml.safe_load((destination / "params.yaml").read_text())
    for section, values in overrides.items():
        params[section] |= values
    (destination / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    run(["git", "init", "-q"], destination)
    run(["dvc", "init", "-q"], destination)
    run(["dvc", "config", "core.analytics", "false"], destination)
    return destination


def run(command: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(cwd), OMP_NUM_THREADS="1")
    bin_dir = str(Path(sys.executable).parent)  # the venv's dvc, torchrun and python
    env["PATH"] = bin_dir + os.pathsep + env["PATH"]
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"{command} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


BAD_TREE_COUNTS = {"train": 2, "val": 1, "test": 1}


# a subprocess of a test that runs this long is hung, not slow: generous, so that a busy
# machine never fails a test that would pass
SUBPROCESS_TIMEOUT_S = 1800


def base_params() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def tiny_params() -> dict:
    """params.yaml with the shrunk pipeline's sections (``SHRUNK``): a render of seconds."""
    params = base_params()
    for section, values in SHRUNK.items():
        params[section] |= values
    return params


def run_stage(stage: str, args: list[str], cwd: Path, params: dict) -> subprocess.CompletedProcess:
    """Run ``python -m stages.<stage>`` in ``cwd`` with ``params`` as its params.yaml."""
    (cwd / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", f"stages.{stage}", *args]
    return subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S
    )


def prepare_args(out: Path) -> list[str]:
    return [
        "--synthetic",
        str(out / "unused"),  # data.source is cityscapes: data.root is read instead
        "--prepared",
        str(out / "prepared"),
        "--gen0",
        str(out / "gen_0"),
        "--panels",
        str(out / "panels"),
        "--metrics",
        str(out / "prepare.json"),
    ]


# ------------------------------------------------- a command in a forked process of its own

_PRELOADED: set[str] = set()


def forkserver(preload: list[str]):
    """The ``multiprocessing`` forkserver context, importing ``preload`` besides what the other
    test files asked for (one forkserver serves every file that runs in this process)."""
    import multiprocessing

    _PRELOADED.update(preload)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(sorted(_PRELOADED))
    return context


def run_stage_forked(
    context, stage: str, args: list[str], cwd: Path, params: dict, timeout_s: float = 120
) -> subprocess.CompletedProcess:
    """``run_stage`` in a process forked from ``context`` (``forkserver``): the same exit
    status, stdout and stderr, without the seconds of imports of a fresh interpreter."""
    (cwd / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    forked = ForkedRun(
        context, timeout_s, args, cwd, cwd / "logs", stage=stage, separate_stderr=True
    )
    code = forked.wait()
    return subprocess.CompletedProcess(args, code, forked.output, forked.errors)


def forked_child(
    argv: list,
    cwd: str,
    log: str,
    stage: str | None,
    umask: int | None,
    threads: int,
    setup,
    err_log: str | None = None,
) -> None:
    """Run in the forked process: ``depthloop ARGV`` or ``python -m stages.STAGE ARGV``, after
    ``setup()`` (a module-level function: one fault to inject), if given; stdout to ``log``,
    stderr there too or, given ``err_log``, there."""
    import runpy

    import torch

    from depthloop.cli import main

    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 1)
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    os.dup2(fd if err_log is None else os.open(err_log, flags), 2)
    os.chdir(cwd)
    torch.set_num_threads(threads)
    if umask is not None:
        os.umask(umask)
    if setup is not None:
        setup()
    if stage is None:
        main([os.fsdecode(arg) for arg in argv])
        return
    sys.argv = [f"stages/{stage}.py", *map(os.fsdecode, argv)]
    runpy.run_module(f"stages.{stage}", run_name="__main__")


class ForkedRun:
    """One command in its own process, forked from ``context`` (a forkserver that imported
    depthloop once: a real exit status and real signals without seconds of imports per case);
    ``wait`` gives its exit status (-N: killed by signal N), ``output`` what it printed (with
    ``separate_stderr``: its stdout, and ``errors`` its stderr)."""

    def __init__(
        self,
        context,
        timeout_s: float,
        argv,
        cwd: Path,
        logs: Path,
        stage: str | None = None,
        umask: int | None = None,
        setup=None,
        threads: int = 1,
        separate_stderr: bool = False,
    ) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.log = logs / f"run{len(list(logs.iterdir()))}.log"
        self.err_log = self.log.with_suffix(".err") if separate_stderr else None
        self.timeout_s = timeout_s
        err_log = None if self.err_log is None else str(self.err_log)
        args = ([str(a) for a in argv], str(cwd), str(self.log), stage, umask, threads, setup)
        self.process = context.Process(target=forked_child, args=(*args, err_log))
        self.process.start()

    def wait(self) -> int:
        import pytest

        self.process.join(self.timeout_s)
        if self.process.exitcode is None:
            self.process.kill()
            self.process.join()
            pytest.fail(f"still running after {self.timeout_s} s:\n{self.output}")
        return self.process.exitcode

    @property
    def output(self) -> str:
        return self.log.read_bytes().decode("utf-8", "replace")

    @property
    def errors(self) -> str:
        """What it wrote to stderr (``separate_stderr``; else it is in ``output``)."""
        assert self.err_log is not None, "ForkedRun(..., separate_stderr=True) keeps stderr apart"
        return self.err_log.read_bytes().decode("utf-8", "replace")

    @property
    def last_line(self) -> str:
        lines = [line for line in re.split(r"[\r\n]", self.output) if line.strip()]
        return lines[-1] if lines else ""


def shown(path: Path | str) -> str:
    """How a path appears in a message (a name that is not UTF-8 prints escaped)."""
    return str(path).encode("utf-8", "backslashreplace").decode()


def snapshot(root: Path) -> dict[str, str]:
    """sha256 of every file and the set of folders and links under ``root``."""
    entries = {}
    for path in sorted(root.rglob("*")):
        key = shown(path.relative_to(root))
        if path.is_symlink():
            entries[key] = f"link -> {os.readlink(path)}"
        elif path.is_dir():
            entries[key] = "folder"
        else:
            entries[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return entries


# ------------------------------------ the user's folder of the command's end-to-end cases

MODEL_SIZE = (32, 16)
MODEL_ARGS = {"in_channels": 2, "out_channels": 1, "base_width": 4, "depth": 2, "separable": False}
# a case that runs this long is hung: ForkedRun fails it
CASE_TIMEOUT_S = 60
FIRST = Frame("test", "city1", 0, 0)
INPUT = "is, holds or lies inside the input"  # the guards' words for an output over an input
BAD_NAME = os.fsdecode(b"bad\xffname")  # a file name that is not UTF-8


def save_tiny_model(path: Path, kind: str, args: dict) -> Path:
    """A tiny U-Net (seed 0) of ``kind`` whose output sits around 6 px, saved as its stage
    saves one (a completion model of 5 input channels as one with RGB)."""
    import torch

    from depthloop.network.unet import UNet

    torch.manual_seed(0)
    model = UNet(**args).eval()
    with torch.no_grad():
        output_bias(model).fill_(0.2)  # about 6 px: holes get a positive value
    save_tiny_checkpoint(path, model, kind, args, MODEL_SIZE, 32.0)
    if args["in_channels"] == 5:  # completion with RGB: what the stage stores for use_rgb
        raw = torch.load(path, weights_only=True)
        raw["extra"]["use_rgb"] = True
        torch.save(raw, path)
    return path


def write_user_folder(root: Path) -> Path:
    """The user's folder of the command's cases (the ``work`` fixture): a tree without right
    views, checkpoints (completion, completion with RGB, loop, guided), the confidence table
    at models/confidence.json and a user's notes; every case snapshots it."""
    from depthloop.network.checkpoint import COMPLETION_KIND, LOOP_KIND

    write_tiny_tree(root / "cityscapes", {"val": 2, "test": 2}, with_right=False)
    models = root / "models"
    save_tiny_model(models / "completion.pt", COMPLETION_KIND, MODEL_ARGS)
    save_tiny_model(models / "completion_rgb.pt", COMPLETION_KIND, MODEL_ARGS | {"in_channels": 5})
    save_tiny_model(models / "unet.pt", LOOP_KIND, MODEL_ARGS | {"in_channels": 3})
    tiny_guided_checkpoint(models / "guided.pt")
    tiny_confidence_table(models / "confidence.json")  # calibrates the guided confidence
    (root / "notes.txt").write_text("a user's own notes\n")
    return root


def tree(work: Path) -> Path:
    return work / "cityscapes"


def model(work: Path, name: str = "completion") -> Path:
    return work / "models" / f"{name}.pt"


def guided(work: Path) -> list:
    return ["--model", model(work, "guided")]


def one_disparity(work: Path) -> Path:
    return frame_path(tree(work), "disparity", FIRST)


def one_frame(work: Path) -> list:
    """A single disparity map and its RGB image (the guided filler reads both)."""
    return [one_disparity(work), "--rgb", frame_path(tree(work), "leftImg8bit", FIRST)]


def temporaries(folder: Path) -> list[str]:
    """The names of the temporaries in ``folder``."""
    from depthloop.io.temporaries import TMP_PREFIX

    return sorted(p.name for p in folder.iterdir() if p.name.startswith(TMP_PREFIX))


def without(entries: dict[str, str], top: str) -> dict[str, str]:
    """``entries`` (a ``snapshot``) less ``top`` and everything under it."""
    return {k: v for k, v in entries.items() if k != top and not k.startswith(top + os.sep)}


def non_utf8_city(root: Path) -> Path:
    """Rename the test split's city folder to a name that is not UTF-8; return one image."""
    for kind in ("leftImg8bit", "disparity", "camera", "disparity_gt"):
        folder = root / kind / "test" / "city1"
        if folder.exists():
            for path in folder.iterdir():
                path.rename(path.with_name(path.name.replace("city1", BAD_NAME)))
            folder.rename(folder.with_name(BAD_NAME))
    return sorted((root / "leftImg8bit" / "test" / BAD_NAME).iterdir())[0]


def forked_case(argv, cwd: Path, logs: Path, **options) -> ForkedRun:
    """``depthloop ARGV`` (``stage``: a stage) forked from the test files' forkserver."""
    return ForkedRun(forkserver([]), CASE_TIMEOUT_S, argv, cwd, logs, **options)


def assert_refused(
    result: ForkedRun, code: int, path, problem: str, prog: str = "depthloop"
) -> None:
    """``result`` exits ``code`` without a traceback, its last line the error naming ``path``
    and holding ``problem``."""
    assert result.wait() == code, result.output
    assert "Traceback" not in result.output, result.output
    assert result.last_line.startswith(f"{prog}: error: {shown(path)}: "), result.last_line
    assert problem in result.last_line, result.last_line


def refuse_case(work, tmp_path, argv, path, problem, cwd=None, code=2) -> ForkedRun:
    """Run ``depthloop ARGV``: it must fail cleanly and leave ``work`` exactly as it was."""
    before = snapshot(work)
    result = forked_case(argv, cwd or work, tmp_path / "logs")
    assert_refused(result, code, path, problem)
    assert snapshot(work) == before
    return result


def stage_project(work: Path, tmp_path: Path, splits=("val", "test")) -> Path:
    """A project folder beside ``work`` (not above it) whose params read the work tree."""
    params = base_params()
    params["data"] |= {"source": "cityscapes", "root": str(tree(work)), "splits": list(splits)}
    params["prepare"] |= {"width": 32, "height": 16, "panels": 1}
    project = tmp_path / "project"
    project.mkdir(exist_ok=True)
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return project


def flags(options: dict) -> list:
    return [item for key, value in options.items() for item in (f"--{key}", value)]


def prepare_options(work: Path, **changes) -> dict:
    out = work / "out"
    return {
        "synthetic": out / "unused",
        "prepared": out / "prepared",
        "gen0": out / "gen_0",
        "panels": out / "panels",
        "metrics": out / "prepare.json",
    } | changes


def stage_case(work, tmp_path, stage, options, path, problem, splits=("val", "test")):
    """Run ``python -m stages.STAGE``: it must refuse ``path`` and leave ``work`` as it was."""
    project = stage_project(work, tmp_path, splits)
    (work / "results").mkdir(exist_ok=True)
    (work / "results" / "mine.txt").write_text("keep me\n")
    before = snapshot(work)
    result = forked_case(flags(options), project, tmp_path / "logs", stage=stage)
    assert_refused(result, 2, path, problem, prog=stage)
    assert snapshot(work) == before
    return result
