"""Split per-frame work over processes: shard i takes frames i, i + n, i + 2n, ..."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence

import torch


def interleaved_shard(items: Sequence, index: int, count: int) -> list:
    """The ``index``-th of ``count`` interleaved shards of ``items``: items index, index +
    count, ... in their order, so the shards are disjoint and together hold every item (the
    stages' frames, and a tree's frames under ``depthloop fill --shard``)."""
    return list(items[index::count])


def _run_one(job: tuple[Callable, Sequence, int, int, tuple]) -> object:
    fn, items, index, count, args = job
    # each process gets its share of the cores, so n shards do not oversubscribe them
    torch.set_num_threads(max(1, (os.cpu_count() or 1) // count))
    return fn(interleaved_shard(items, index, count), *args)


def run_sharded(fn: Callable, items: Sequence, workers: int, *args) -> list:
    """Call ``fn(shard, *args)`` for each of ``workers`` shards; return the results in order.

    One worker runs in this process. ``fn`` must write disjoint outputs per item, so the
    result does not depend on the number of workers.
    """
    if workers <= 1:
        return [fn(list(items), *args)]
    jobs = [(fn, items, index, workers, args) for index in range(workers)]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.map(_run_one, jobs)
