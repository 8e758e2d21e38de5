"""The execution layer: one map over items in this process or in spawned workers, each worker
built once per process, results in order or as they finish, pools gone when the engine closes."""

from __future__ import annotations

import os

import pytest

from depthnav.engines import InProcess, SpawnPool, Task, open_engine
from depthnav.errors import DepthnavError

BUILT: list[int] = []
"""The processes (pids) in which a worker was built, in this process's view."""


class Shift:
    """A worker: item -> (item + offset, the pid that ran it, how many workers this process built)."""

    def __init__(self, offset: int) -> None:
        BUILT.append(os.getpid())
        self.offset, self.builds = offset, len(BUILT)

    def __call__(self, item: int) -> tuple[int, int, int]:
        return item + self.offset, os.getpid(), self.builds


def shift(offset: int) -> Shift:
    return Shift(offset)


def test_in_process_builds_one_worker_and_keeps_the_order():
    BUILT.clear()
    engine = InProcess()
    task = Task(shift, (10,))
    assert [r[0] for r in engine.map(task, [3, 1, 2])] == [13, 11, 12]
    assert [r[0] for r in engine.map(task, [5])] == [15]
    assert BUILT == [os.getpid()]  # built once, kept for the second map
    local = Shift(100)
    assert [r[0] for r in engine.map(Task(shift, (10,), local=local), [1])] == [101]  # the stage's own worker
    assert list(engine.map(task, [])) == []


def test_a_spawn_pool_builds_one_worker_per_process_in_order_or_as_finished():
    items = list(range(40))
    with open_engine(2) as engine:
        assert isinstance(engine, SpawnPool)
        ordered = list(engine.map(Task(shift, (1,)), items, ordered=True))
        unordered = list(engine.map(Task(shift, (1,)), items, ordered=False))
        processes = [m.process for crew in engine.crews for m in crew.members]
    assert [r[0] for r in ordered] == [i + 1 for i in items]
    assert sorted(r[0] for r in unordered) == [i + 1 for i in items]
    pids = {r[1] for r in ordered}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert {r[2] for r in ordered + unordered} == {1}  # every worker process built exactly one worker
    assert processes == []  # each map's workers ended once its results were all in


def test_worker_counts_are_checked():
    with open_engine(1) as engine:
        assert isinstance(engine, InProcess)
    for bad in (0, 10_000):
        with pytest.raises(DepthnavError, match="--workers must be in 1.."):
            with open_engine(bad):
                pass
