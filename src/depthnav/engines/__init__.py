"""The execution layer: how a stage's tasks run, chosen once by ``--workers`` and ``--dask``.

A stage describes its work as a :class:`~.base.Task`: a module-level factory and its payload,
from which each process (each worker thread, on dask) builds its own worker once, a callable
that turns one item (a block index, an episode spec) into one result. An engine maps a task over
items and yields the results in order or as they finish:

- :class:`~.local.InProcess`: in this process, one after another;
- :class:`~.local.SpawnPool`: spawned worker processes (EGL contexts do not survive fork), which
  leave Ctrl-C to the main process and are terminated when the engine closes;
- :class:`~.cluster.DaskEngine`: tasks on a dask.distributed cluster, whose workers are first
  checked for depthnav's version, commit and reading of the stage's config.

Generation and navigation both run on it; neither imports the other.
"""

from __future__ import annotations

from contextlib import ExitStack, contextmanager
from typing import Iterator

from depthnav.engines.base import MAX_WORKERS, Engine, Probe, Task, check_worker_count
from depthnav.engines.cluster import CLUSTER_EXTRA, DaskEngine, config_digest, dask_client
from depthnav.engines.local import InProcess, SpawnPool


@contextmanager
def open_engine(workers: int = 1, dask: str | None = None) -> Iterator[Engine]:
    """The engine for ``workers`` local processes, or for the dask cluster ``dask`` (``local``,
    ``local:N`` or ``tcp://HOST:PORT``, reached or refused here); closed on leaving."""
    check_worker_count(workers)
    with ExitStack() as stack:
        engine: Engine = (DaskEngine(stack.enter_context(dask_client(dask))) if dask is not None
                          else InProcess() if workers == 1 else SpawnPool(workers))
        stack.callback(engine.close)  # before the dask client (and its local cluster) closes
        yield engine


__all__ = ["CLUSTER_EXTRA", "MAX_WORKERS", "DaskEngine", "Engine", "InProcess", "Probe", "SpawnPool", "Task",
           "check_worker_count", "config_digest", "dask_client", "open_engine"]
