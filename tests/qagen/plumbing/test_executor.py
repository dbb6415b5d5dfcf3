"""``iter_items``: each result in input order as soon as it is done, on any number of workers."""

from __future__ import annotations

import os

import pytest

from qagen.plumbing.executor import iter_items, map_items


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_iter_items_gives_map_items_results_in_order(workers):
    items = list(range(40))
    got = list(iter_items(_square_and_pid, items, workers=workers, progress=False, chunksize=3))
    assert [r for r, _ in got] == [x * x for x in items]
    assert [r for r, _ in map_items(_square_and_pid, items, workers=workers, progress=False)] == \
        [r for r, _ in got]
    here = {p == os.getpid() for _, p in got}
    assert here == {workers == 1}  # on the workers, or in this process


def test_iter_items_yields_before_the_map_ends_and_stops_when_left():
    it = iter_items(_square_and_pid, list(range(400)), workers=2, progress=False, chunksize=1)
    first, pid = next(it)
    assert first == 0 and pid != os.getpid()
    it.close()  # the caller leaves: the workers are stopped, nothing is left running
    assert not [p for p in _children()]


def _children() -> list[int]:
    try:
        with open(f"/proc/{os.getpid()}/task/{os.getpid()}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []
