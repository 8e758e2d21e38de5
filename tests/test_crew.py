"""Worker processes that cannot hang their map: real spawned processes, real signals.

- Workers killed while idle (as a SIGTERM to the process group kills them): the engine still
  closes at once (multiprocessing.Pool's terminate() waited for ever on the queue lock a dead
  idle worker held).
- A worker killed alone mid-item (out of memory, say): the map raises WorkerLost naming the
  signal (a Pool replaced the worker and waited for ever for the lost item's result).
- A worker's error, and a worker that cannot be built, reach the caller as the error raised.
- Items go one to each worker before a second to any, and come back in order when asked.
- A SIGTERM while workers are being spawned is put off until they have started.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Any, Callable

import pytest

from depthnav.engines import SpawnPool, Task, open_engine
from depthnav.engines.crew import RemoteTraceback, how_it_ended
from depthnav.engines.local import signals_held_while_spawning
from depthnav.errors import DepthnavError, WorkerLost

HANG_S = 30.0
"""Longer than any of these waits may take when nothing hangs, seconds (the slow items sleep 60 s)."""


class Sleeper:
    """A worker: item (seconds to sleep, or an error message to raise) -> (item, this pid)."""

    def __call__(self, item: float | str) -> tuple[float | str, int]:
        if isinstance(item, str):
            raise DepthnavError(item)
        time.sleep(item)
        return item, os.getpid()


def sleeper() -> Sleeper:
    return Sleeper()


def broken(message: str) -> Sleeper:
    raise DepthnavError(message)


def _within(fn: Callable[[], Any], seconds: float = HANG_S) -> Any:
    """``fn()`` in a thread: its value, or its error raised here; fails if it is not back in ``seconds``."""
    box: dict[str, Any] = {}

    def go() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the test thread
            box["error"] = exc

    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"still waiting after {seconds:.0f} s: hung"
    if "error" in box:
        raise box["error"]
    return box["value"]


def _worker_pids(engine: SpawnPool) -> list[int]:
    return [m.process.pid for crew in engine.crews for m in crew.members]


def test_workers_killed_while_idle_do_not_hang_the_close():
    with open_engine(2) as engine:
        assert isinstance(engine, SpawnPool)
        results = engine.map(Task(sleeper, ()), [0.0, 60.0], ordered=False)
        first, fast = next(results)  # the other worker is in its 60 s item
        assert first == 0.0
        for pid in _worker_pids(engine):
            os.kill(pid, signal.SIGTERM)  # the idle one and the busy one, as a SIGTERM to the group does
        _within(engine.close)
        assert _worker_pids(engine) == []


def test_a_worker_killed_mid_item_is_a_lost_worker_not_a_hang():
    with open_engine(2) as engine:
        results = engine.map(Task(sleeper, ()), [0.0, 60.0], ordered=False)
        _, fast = next(results)
        busy = [pid for pid in _worker_pids(engine) if pid != fast]
        assert len(busy) == 1
        os.kill(busy[0], signal.SIGKILL)
        with pytest.raises(WorkerLost, match=rf"worker process {busy[0]} was killed by SIGKILL \(out of memory\?\)"):
            _within(lambda: next(results))
        assert _worker_pids(engine) == []  # the crew is stopped on the way out


def test_a_worker_error_and_a_failed_build_reach_the_caller():
    with open_engine(2) as engine:
        with pytest.raises(DepthnavError, match="^block 3 is bad$") as info:
            _within(lambda: list(engine.map(Task(sleeper, ()), [0.0, "block 3 is bad", 0.0])))
        assert isinstance(info.value.__cause__, RemoteTraceback)
        assert "test_crew.py" in str(info.value.__cause__)  # the worker's own traceback
        with pytest.raises(DepthnavError, match="^cannot build$"):
            _within(lambda: list(engine.map(Task(broken, ("cannot build",)), [0.0, 0.0])))


def test_items_are_shared_out_and_come_back_in_order():
    with open_engine(2) as engine:
        done = _within(lambda: list(engine.map(Task(sleeper, ()), [0.3, 0.0, 0.0, 0.0, 0.0], ordered=True)))
    assert [item for item, _ in done] == [0.3, 0.0, 0.0, 0.0, 0.0]
    assert len({pid for _, pid in done}) == 2  # the second item went to the other worker, not behind the first


def test_how_a_worker_ended_is_said_plainly():
    assert how_it_ended(-signal.SIGKILL) == "was killed by SIGKILL (out of memory?)"
    assert how_it_ended(-signal.SIGTERM) == "was killed by SIGTERM"
    assert how_it_ended(3) == "exited with status 3"


def test_a_sigterm_while_workers_spawn_is_put_off_until_they_have_started():
    # one that cut a start short left the new worker a truncated start-up message (a traceback
    # from multiprocessing's spawn code) and the main process's stderr on the workers' relay pipe
    class Stop(Exception):
        pass

    def stop(signum: int, frame: object) -> None:
        raise Stop()

    saved_term, saved_int = signal.signal(signal.SIGTERM, stop), signal.getsignal(signal.SIGINT)
    reached = False
    try:
        with pytest.raises(Stop):
            with signals_held_while_spawning():
                assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # inherited by the new workers
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.2)  # the handler would have run here
                reached = True
        assert reached
        assert signal.getsignal(signal.SIGTERM) is stop and signal.getsignal(signal.SIGINT) is saved_int
    finally:
        signal.signal(signal.SIGTERM, saved_term)
