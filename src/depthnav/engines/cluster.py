"""The dask.distributed engine: each item is one task on a cluster.

``--dask local[:N]`` starts a local cluster of N worker processes (default: one per core);
``--dask tcp://HOST:PORT`` uses a running scheduler. Before any work every worker reports its
depthnav version, commit and its reading of the stage's config (the stage's :class:`Probe`); a
worker that differs from the client, or cannot write or read the paths the stage names, stops the
run with one line naming it. A worker that dies mid-task loses nothing the stage keeps: the
scheduler runs the task again on another worker. :meth:`DaskEngine.map_then` chains a second task
to each group of items (generation: a shard file written by a worker once its blocks are done). Each worker thread keeps its own worker (a GL
context belongs to the thread that made it).
"""

from __future__ import annotations

import hashlib
import logging
import os
import threading
from contextlib import contextmanager
from collections import deque
from itertools import islice
from typing import Any, Callable, Iterable, Iterator

import yaml

import depthnav
from depthnav.config import dump_yaml, from_dict
from depthnav.engines.base import Probe, Task
from depthnav.errors import DepthnavError
from depthnav.provenance import git_commit

CLUSTER_EXTRA = "pip install 'depthnav[cluster]'"
CONNECT_TIMEOUT_S = 5
WINDOW_PER_THREAD = 8
"""Tasks kept submitted per worker thread: items go to the cluster as it takes them, so a run
of millions neither waits for millions of submissions nor holds a future for each."""
_CACHE: dict[tuple[str, int], Any] = {}
"""Per worker thread: the worker of each task seen (its renderer and models are kept)."""


class _EarlyCancelNameError(logging.Filter):
    """Drops the one record dask.distributed (2026.11) logs, as a traceback, when Ctrl-C or
    SIGTERM reaches a client call before its coroutine has started: ``sync()`` then schedules
    a cancel that reads its not yet assigned future (``NameError: cannot access free variable
    'future'``). It is harmless (the call had not begun) and came above the run's one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, NameError) and "free variable 'future'" in str(exc))


def _drop_early_cancel_errors() -> None:
    """Install :class:`_EarlyCancelNameError` on tornado's callback logger, once per process
    (it stays: the cancel can run on the client's event loop after the client has closed)."""
    logger = logging.getLogger("tornado.application")
    if not any(isinstance(f, _EarlyCancelNameError) for f in logger.filters):
        logger.addFilter(_EarlyCancelNameError())


@contextmanager
def dask_client(spec: str) -> Iterator[Any]:
    """A dask client for ``local``, ``local:N`` or ``tcp://HOST:PORT``; closed (with the local
    cluster it started) on leaving."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise DepthnavError(f"--dask needs dask.distributed: {CLUSTER_EXTRA}") from None
    _drop_early_cancel_errors()
    cluster = None
    if spec == "local" or spec.startswith("local:"):
        count = spec.partition(":")[2]
        if count and not (count.isdigit() and 1 <= int(count) <= 64):
            raise DepthnavError(f"--dask {spec}: the worker count after 'local:' must be 1..64")
        workers = int(count) if count else max(os.cpu_count() or 1, 1)
        # dask's own warnings stay out of the command's stderr (a task cancelled mid-run by Ctrl-C
        # logged one from its worker process), and the scheduler's HTTP server takes a free port
        # on loopback (its default, 8787, warned in four lines when another cluster had it)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
        client = Client(cluster)
    elif spec.startswith("tcp://"):
        try:
            client = Client(spec, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            why = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
            raise DepthnavError(f"cannot reach the dask scheduler at {spec} within {CONNECT_TIMEOUT_S} s ({why}); "
                                "start it with `dask scheduler` or check the address") from None
    else:
        raise DepthnavError(f"--dask {spec!r} must be local, local:N or tcp://HOST:PORT")
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def config_digest(cls: type, config_yaml: str) -> str:
    """A digest of config class ``cls`` read from ``config_yaml`` and written back, as this
    process reads it (a probe function for stages whose task payload is a config)."""
    read = dump_yaml(from_dict(cls, yaml.safe_load(config_yaml)))
    return hashlib.sha256(read.encode()).hexdigest()[:16]


def _identity(function: Callable[..., str], args: tuple[Any, ...]) -> dict[str, str]:
    return {"version": depthnav.__version__, "commit": str(git_commit()), "config": function(*args)}


def _worker_report(function: Callable[..., str], args: tuple[Any, ...], writes: str, reads: list[str]) -> dict[str, Any]:
    cannot = [] if not writes or (os.path.isdir(writes) and os.access(writes, os.W_OK)) else [f"write {writes}"]
    cannot += [f"read {p}" for p in reads if not os.access(p, os.R_OK)]
    return {**_identity(function, args), "cannot": cannot}


def _dask_call(item: Any, factory: Callable[..., Callable[[Any], Any]], payload: tuple[Any, ...], worker_key: str) -> Any:
    """One item, run on a worker thread by the worker its task's factory built there."""
    slot = (worker_key, threading.get_ident())
    worker = _CACHE.get(slot)
    if worker is None:
        worker = _CACHE[slot] = factory(*payload)
    return worker(item)


def _value(value: Any) -> Any:
    return value


def _members_then_ends(groups: Iterable[tuple[Any, list[Any]]]) -> Iterator[tuple[bool, Any, Any]]:
    """(True, key, item) for each of a group's items, then (False, key, None) for its end."""
    for key, members in groups:
        for item in members:
            yield True, key, item
        yield False, key, None


class DaskEngine:
    """Items as tasks on the cluster behind ``client`` (each retried twice on a lost worker)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.futures: set[Any] = set()
        """Submitted and not yet read: cancelled on close."""

    def check(self, probe: Probe) -> int:
        """Refuse, in one line, workers that differ from this client, cannot write
        ``probe.writes`` or cannot read ``probe.reads``; returns the number of workers."""
        client = self.client
        reports = client.run(_worker_report, probe.function, probe.args, str(probe.writes or ""),
                             [str(p) for p in probe.reads])
        if not reports:
            raise DepthnavError(f"the dask scheduler {client.scheduler.address} has no workers; start some with "
                                f"`dask worker {client.scheduler.address}`")
        mine = _identity(probe.function, probe.args)
        for worker, report in sorted(reports.items()):
            for key, what in (("version", "depthnav version"), ("commit", "depthnav commit"),
                              ("config", "reading of the config")):
                if report[key] != mine[key]:
                    raise DepthnavError(f"dask worker {worker} has another {what} ({report[key]}) than this client "
                                        f"({mine[key]}); install the same depthnav on every worker")
            if report["cannot"]:
                raise DepthnavError(f"dask worker {worker} cannot {' or '.join(report['cannot'])}; put it on storage "
                                    "every worker and the client share")
        return len(reports)

    def map(self, task: Task, items: Iterable[Any], ordered: bool = True) -> Iterator[Any]:
        """``task`` over ``items``, kept at most :meth:`window` tasks ahead of the results read:
        the items are iterated as the cluster takes them (a run of millions starts at once), and
        each result is released once read."""
        from dask.distributed import as_completed

        submit, source = self._submitter(task), iter(items)
        running = deque(submit(item) for item in islice(source, self.window()))
        if ordered:
            while running:
                result = self._take(running.popleft())
                running.extend(submit(item) for item in islice(source, 1))
                yield result
            return
        pending = as_completed(running)
        for future in pending:
            result = self._take(future)
            for item in islice(source, 1):
                pending.add(submit(item))
            yield result

    def map_then(self, task: Task, groups: Iterable[tuple[Any, list[Any]]], then: Task) -> Iterator[tuple[bool, Any]]:
        """Each group's items as tasks of ``task`` and, as soon as all of a group's are done, one
        task of ``then`` on (the group's key, []), run by whichever worker is free; yields (False,
        an item's result) and (True, a group's result) as each finishes. The groups are iterated
        as the cluster takes their items, at most :meth:`window` tasks ahead.

        The second task is submitted from here once the group's results are in, not as a task
        depending on theirs, and every result is released once read: a lost worker then costs
        only its running task (the stage keeps its results on shared storage), never the
        recomputation of results that were held in its memory."""
        from dask.distributed import as_completed

        submit, submit_then = self._submitter(task), self._submitter(then)
        events, window, pending = _members_then_ends(groups), self.window(), as_completed()
        group_of: dict[str, Any] = {}
        open_tasks: dict[Any, int] = {}
        """Per open group: its item tasks not yet finished, plus one until its last item is
        submitted; at 0 the group's ``then`` task goes."""
        follow: set[str] = set()

        def count_down(key: Any) -> None:
            open_tasks[key] -= 1
            if open_tasks[key] == 0:
                del open_tasks[key]
                future = submit_then((key, []))
                follow.add(future.key)
                pending.add(future)

        def top_up() -> None:
            while pending.count() < window:
                is_item, key, item = next(events, (None, None, None))
                if is_item is None:
                    return
                open_tasks.setdefault(key, 1)
                if is_item:
                    future = submit(item)
                    group_of[future.key] = key
                    open_tasks[key] += 1
                    pending.add(future)
                else:
                    count_down(key)

        top_up()
        for future in pending:
            result = self._take(future)
            is_group = future.key in follow
            if is_group:
                follow.discard(future.key)
            else:
                count_down(group_of.pop(future.key))
            top_up()
            yield is_group, result

    def window(self) -> int:
        """How many tasks are kept submitted: WINDOW_PER_THREAD per worker thread (at least 16)."""
        return max(WINDOW_PER_THREAD * sum(self.client.nthreads().values()), 16)

    def _share(self, payload: tuple[Any, ...]) -> Any:
        """The payload as a task's result that every task of it depends on: a scattered copy
        lost with its worker cannot be recovered (seen here: scatter(broadcast=True) had left
        it on one worker), a task's result is computed again."""
        return self.client.submit(_value, payload, pure=False)

    def _submitter(self, task: Task) -> Callable[[Any], Any]:
        """A function submitting one item of ``task`` (its payload shared on the first call)."""
        shared: list[Any] = []

        def submit(item: Any) -> Any:
            if not shared:
                shared.append(self._share(task.payload))
            future = self.client.submit(_dask_call, item, factory=task.factory, payload=shared[0],
                                        worker_key=task.key, pure=False, retries=2)
            self.futures.add(future)
            return future
        return submit

    def _take(self, future: Any) -> Any:
        """A finished task's result, the task released (a worker lost later must not make the
        scheduler run it again)."""
        result = future.result()
        self.futures.discard(future)
        future.release()
        return result

    def close(self) -> None:
        if self.futures:
            self.client.cancel(list(self.futures))
            self.futures.clear()
