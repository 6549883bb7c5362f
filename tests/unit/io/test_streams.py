"""The prefetching reader: order, the second stage's thread, errors where the value is read."""

import threading

import pytest

from depthloop.io.streams import BackgroundWriter, prefetched


def test_items_come_in_order_with_their_loads():
    got = [(item, future.result()) for item, future in prefetched(range(7), lambda i: i * i)]
    assert got == [(i, i * i) for i in range(7)]


def test_then_runs_in_a_thread_of_its_own_after_each_load():
    def load(item):
        return item, threading.current_thread().name

    def then(loaded):
        item, loader = loaded
        return item, loader, threading.current_thread().name

    got = [future.result() for _, future in prefetched(range(5), load, then=then)]
    assert [item for item, _, _ in got] == list(range(5))
    loaders = {loader for _, loader, _ in got}
    preparers = {preparer for _, _, preparer in got}
    caller = threading.current_thread().name
    assert len(loaders) == len(preparers) == 1
    assert loaders.isdisjoint(preparers) and caller not in loaders | preparers
    assert next(iter(preparers)).startswith("prepare")


@pytest.mark.parametrize("failing", ["load", "then"])
def test_an_error_of_either_stage_is_raised_by_that_item_only(failing):
    def load(item):
        if failing == "load" and item == 2:
            raise ValueError(f"bad item {item}")
        return item

    def then(item):
        if failing == "then" and item == 2:
            raise ValueError(f"bad item {item}")
        return -item

    results = []
    for item, future in prefetched(range(4), load, then=then):
        if item == 2:
            with pytest.raises(ValueError, match="bad item 2"):
                future.result()
        else:
            results.append(future.result())
    assert results == [0, -1, -3]


def test_the_writer_raises_the_first_error_of_its_writes():
    written = []

    def write(value):
        if value == 1:
            raise OSError("disk full")
        written.append(value)

    with pytest.raises(OSError, match="disk full"), BackgroundWriter() as writer:
        for value in range(3):
            writer.submit(write, value)
    assert 0 in written
