"""Scale measurements behind the "Beyond one machine" claims; prints its numbers.

``python -m tools.scale memory --frames N``
    peak memory of one ``train@k`` epoch (the real stage, as a child process) on a prepared
    tree of N train frames, hard-linked from ``data/prepared`` or, when that does not exist
    yet, from random 240x160 frames. Data streams from disk, so the peak must not grow with N.

``python -m tools.scale small-files --frames N``
    wall time of ``dvc add``, ``dvc status``, ``dvc status`` after one file changed and
    ``dvc commit`` on one generation folder of N distinct 240x160 uint16 disparity PNGs,
    in a temporary git + DVC repository.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from depthloop.io.cityscapes import (
    Frame,
    encode_disparity,
    frame_path,
    read_frame_index,
    read_rgb,
    write_frame_index,
    write_png,
)
from depthloop.params import PARAMS_FILE

ROOT = Path(__file__).resolve().parents[1]  # the repository: its params.yaml and stages/
WIDTH, HEIGHT = 240, 160  # the default model resolution (prepare.width / height)
POOL_FRAMES = 16  # distinct random frames a synthetic tree cycles through
VAL_FRAMES = 8  # fixed, so validation costs the same at every N
SAMPLE_S = 0.2  # how often the process tree's memory is read
BENCH_CITY = "bench"
MEMORY_TRAIN = {"epochs": 1, "batch_size": 8, "base_width": 16, "depth": 4, "nproc": 1}


# ------------------------------------------------------------------------------ memory


def random_pool(root: Path, count: int, seed: int = 0) -> tuple[Path, Path, list[Frame]]:
    """``count`` random RGB + disparity frames at the model resolution: (prepared, gen, frames)."""
    rng = np.random.default_rng(seed)
    prepared, gen = root / "pool_prepared", root / "pool_gen"
    frames = [Frame("train", "pool", 0, i) for i in range(count)]
    for frame in frames:
        write_png(
            frame_path(prepared, "leftImg8bit", frame),
            rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8),
        )
        disparity = rng.uniform(0.0, 64.0, (HEIGHT, WIDTH))
        write_png(
            frame_path(gen, "disparity", frame),
            encode_disparity(disparity, rng.random((HEIGHT, WIDTH)) > 0.5),
        )
    return prepared, gen, frames


def link_or_copy(source: Path, destination: Path) -> None:
    destination.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, destination)
    except OSError:  # another file system: copy instead
        shutil.copyfile(source, destination)


def build_tree(
    work: Path, pool_prepared: Path, pool_gen: Path, pool: list[Frame], train_frames: int
) -> tuple[Path, Path]:
    """A prepared tree and target generation of ``train_frames`` + VAL_FRAMES frames, each
    file a hard link to a pool frame (cycled); returns (prepared, target)."""
    prepared, target = work / "prepared", work / "gen_0"
    frames = [Frame("train", BENCH_CITY, 0, i) for i in range(train_frames)]
    frames += [Frame("val", BENCH_CITY, 0, i) for i in range(VAL_FRAMES)]
    for index, frame in enumerate(frames):
        source = pool[index % len(pool)]
        link_or_copy(
            frame_path(pool_prepared, "leftImg8bit", source),
            frame_path(prepared, "leftImg8bit", frame),
        )
        link_or_copy(
            frame_path(pool_gen, "disparity", source), frame_path(target, "disparity", frame)
        )
    write_frame_index(prepared / "frames.csv", frames)
    return prepared, target


def _tree_pss_kb(pid: int) -> int:
    """Proportional set size of ``pid`` and all its descendants, in KiB."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    total, todo = 0, [pid]
    while todo:
        current = todo.pop()
        todo += children.get(current, [])
        try:
            rollup = Path(f"/proc/{current}/smaps_rollup").read_text()
        except OSError:
            continue
        total += sum(
            int(line.split()[1]) for line in rollup.splitlines() if line.startswith("Pss:")
        )
    return total


def measure(command: list[str], cwd: Path, env: dict) -> dict:
    """Run ``command``; return its wall time, largest-process peak RSS and peak tree PSS."""
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL)
    peak = {"pss": 0}
    done = threading.Event()

    def sample() -> None:
        while not done.wait(SAMPLE_S):
            peak["pss"] = max(peak["pss"], _tree_pss_kb(process.pid))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    # wait4 reports the child's own usage and that of the children it reaped (the DataLoader
    # workers): ru_maxrss is the largest single process's peak, in KiB on Linux
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    done.set()
    sampler.join()
    if process.returncode != 0:
        raise SystemExit(f"scale_bench: {command} exited with {process.returncode}")
    return {
        "wall_s": time.perf_counter() - start,
        "max_rss_mib": usage.ru_maxrss / 1024,
        "peak_tree_pss_mib": peak["pss"] / 1024,
    }


def memory_bench(frames: int, prepared: Path, target: Path, work: Path) -> dict:
    """Peak memory of one train@k epoch on ``frames`` train frames."""
    if (prepared / "frames.csv").is_file() and target.is_dir():
        pool = [f for f in read_frame_index(prepared / "frames.csv") if f.split == "train"]
        pool_prepared, pool_gen, source = prepared, target, str(prepared)
    else:
        pool_prepared, pool_gen, pool = random_pool(work, POOL_FRAMES)
        source = f"{POOL_FRAMES} random {WIDTH}x{HEIGHT} frames ({prepared} does not exist)"
    height, width = read_rgb(frame_path(pool_prepared, "leftImg8bit", pool[0])).shape[:2]
    tree, gen = build_tree(work, pool_prepared, pool_gen, pool, frames)
    params = yaml.safe_load((ROOT / PARAMS_FILE).read_text())
    params["train"] |= MEMORY_TRAIN
    params["prepare"] |= {"width": width, "height": height}
    (work / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))
    command = [sys.executable, "-m", "stages.train", "--k", "1", "--prepared", str(tree)]
    command += ["--target", str(gen), "--model", str(work / "unet.pt")]
    command += ["--log", str(work / "log.tsv")]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    result = measure(command, work, env)
    return {
        "train_frames": frames,
        "val_frames": VAL_FRAMES,
        "source": source,
        "num_workers": params["train"]["num_workers"],
        **MEMORY_TRAIN,
        "resolution": f"{width}x{height}",
        **result,
    }


# ------------------------------------------------------------------------- small files


def disparity_map(index: int) -> np.ndarray:
    """A distinct disparity-like map: a sloped plane, sensor noise and rectangular holes."""
    rng = np.random.default_rng(index)
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    disparity = 2.0 + rng.uniform(0.05, 0.3) * ys + rng.uniform(-0.05, 0.05) * xs
    disparity += rng.normal(0.0, 0.05, disparity.shape)
    valid = np.ones(disparity.shape, bool)
    for _ in range(8):
        y, x = rng.integers(0, HEIGHT - 8), rng.integers(0, WIDTH - 8)
        valid[y : y + rng.integers(4, 40), x : x + rng.integers(4, 60)] = False
    return encode_disparity(disparity, valid)


def timed(command: list[str], cwd: Path) -> tuple[float, str]:
    start = time.perf_counter()
    result = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"scale_bench: {command} failed:\n{result.stderr[-2000:]}")
    return elapsed, result.stdout


def small_files_bench(frames: int, work: Path) -> dict:
    """DVC's cost on one generation folder of ``frames`` disparity PNGs."""
    dvc = str(Path(sys.executable).parent / "dvc")
    for command in (["git", "init", "-q"], [dvc, "init", "-q"]):
        timed(command, work)
    timed([dvc, "config", "core.analytics", "false"], work)
    generation = work / "data" / "gen_1"
    start = time.perf_counter()
    paths = []
    for index in range(frames):
        frame = Frame("train", BENCH_CITY, 0, index)
        paths.append(frame_path(generation, "disparity", frame))
        write_png(paths[-1], disparity_map(index))
    write_s = time.perf_counter() - start
    size = sum(path.stat().st_size for path in paths)
    add_s, _ = timed([dvc, "add", "data/gen_1"], work)
    status_s, clean = timed([dvc, "status"], work)
    write_png(paths[len(paths) // 2], disparity_map(frames + 1))  # one file changed
    changed_s, changed = timed([dvc, "status"], work)
    commit_s, _ = timed([dvc, "commit", "-f", "data/gen_1.dvc"], work)
    after_s, after = timed([dvc, "status"], work)
    cache_type = subprocess.run(
        [dvc, "config", "cache.type"], cwd=work, capture_output=True, text=True
    ).stdout.strip()
    return {
        "files": frames,
        "total_mib": size / 2**20,
        "write_pngs_s": write_s,
        "dvc_add_s": add_s,
        "dvc_status_s": status_s,
        "dvc_status_after_one_change_s": changed_s,
        "dvc_commit_s": commit_s,
        "dvc_status_after_commit_s": after_s,
        "status_clean": "up to date" in clean,
        "status_saw_change": "modified" in changed,
        "status_clean_after_commit": "up to date" in after,
        "cache_type": cache_type or "default (reflink, copy)",
    }


# ---------------------------------------------------------------------------------- main


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    sub = parser.add_subparsers(dest="bench", required=True)
    memory = sub.add_parser("memory", help="peak memory of one train@k epoch")
    memory.add_argument("--frames", type=int, default=200, help="train frames")
    memory.add_argument("--prepared", type=Path, default=Path("data/prepared"))
    memory.add_argument("--target", type=Path, default=Path("data/gen_0"))
    small = sub.add_parser("small-files", help="dvc on one folder of many PNGs")
    small.add_argument("--frames", type=int, default=2000, help="disparity PNGs")
    for each in (memory, small):
        each.add_argument("--work", type=Path, help="scratch folder (default: a temp folder)")
    args = parser.parse_args()
    if args.frames <= 0:
        parser.error("--frames must be positive")
    work = Path(tempfile.mkdtemp(prefix=f"scale_bench_{args.bench}_", dir=args.work)).resolve()
    try:
        if args.bench == "memory":
            result = memory_bench(args.frames, args.prepared, args.target, work)
        else:
            result = small_files_bench(args.frames, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
