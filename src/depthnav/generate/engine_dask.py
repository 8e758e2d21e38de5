"""Generation and navigation on dask.distributed: each block of samples, or each episode, is
one task.

`depthnav generate ... --dask local[:N]` starts a local cluster of N worker processes (default:
one per core); `--dask tcp://HOST:PORT` uses a running scheduler. Workers render and label their
blocks and write them as part files into the run's ``OUT.partial/`` directory, which every worker
and the client must see (shared storage); the client assembles the file as the parts arrive, as
with the built-in process pool, so the file is the same array for array, and a run interrupted
under one engine resumes under the other. A worker that dies mid-task loses nothing: part files
are written atomically and the scheduler runs the task again on another worker.

For `navigate --dask` the workers run episodes and send back their results; the client writes
the episode table in episode order, as with the process pool; the model files must be on storage
every worker sees.

Before any work every worker reports its depthnav version, commit and its reading of the
config; a worker that differs from the client, or cannot see the partial directory (or the model
files), stops the run with one line naming it. Each worker thread keeps its own renderer (a GL
context belongs to the thread that made it).
"""

from __future__ import annotations

import hashlib
import os
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml

from depthnav.errors import DepthnavError

CLUSTER_EXTRA = "pip install 'depthnav[cluster]'"
CONNECT_TIMEOUT_S = 5
_CACHE: dict[tuple[str, int], Any] = {}
"""Per worker thread: the sample generator or episode runner of each config seen (its renderer
and models are kept)."""


@contextmanager
def dask_client(spec: str) -> Iterator[Any]:
    """A dask client for ``local``, ``local:N`` or ``tcp://HOST:PORT``; closed (with the local
    cluster it started) on leaving."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise DepthnavError(f"--dask needs dask.distributed: {CLUSTER_EXTRA}") from None
    cluster = None
    if spec == "local" or spec.startswith("local:"):
        count = spec.partition(":")[2]
        if count and not (count.isdigit() and 1 <= int(count) <= 64):
            raise DepthnavError(f"--dask {spec}: the worker count after 'local:' must be 1..64")
        workers = int(count) if count else max(os.cpu_count() or 1, 1)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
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


def identity(config_yaml: str) -> dict[str, str]:
    """What must agree between the client and every worker: depthnav's version and commit, and
    the config (a generation or navigation config) as this process reads it back (a digest)."""
    import depthnav
    from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml, from_dict
    from depthnav.provenance import git_commit

    data = yaml.safe_load(config_yaml)
    read = dump_yaml(from_dict(NavigateConfig if "planner" in data else GenerateConfig, data))
    return {"version": depthnav.__version__, "commit": str(git_commit()),
            "config": hashlib.sha256(read.encode()).hexdigest()[:16]}


def _worker_report(config_yaml: str, root: str, reads: list[str]) -> dict[str, Any]:
    sees = (not root or (os.path.isdir(root) and os.access(root, os.W_OK))) and all(os.access(p, os.R_OK)
                                                                                   for p in reads)
    return {**identity(config_yaml), "sees": sees}


def check_workers(client: Any, config_yaml: str, root: Path | None, reads: tuple[Path, ...] = ()) -> int:
    """Refuse, in one line, workers that differ from this client, cannot write ``root`` or cannot
    read ``reads``; returns the number of workers."""
    reports = client.run(_worker_report, config_yaml, str(root or ""), [str(p) for p in reads])
    if not reports:
        raise DepthnavError(f"the dask scheduler {client.scheduler.address} has no workers; start some with "
                            f"`dask worker {client.scheduler.address}`")
    mine = identity(config_yaml)
    for worker, report in sorted(reports.items()):
        for key, what in (("version", "depthnav version"), ("commit", "depthnav commit"),
                          ("config", "reading of the config")):
            if report[key] != mine[key]:
                raise DepthnavError(f"dask worker {worker} has another {what} ({report[key]}) than this client "
                                    f"({mine[key]}); install the same depthnav on every worker")
        if not report["sees"]:
            what = f"write {root}" if root is not None else f"read {', '.join(map(str, reads))}"
            raise DepthnavError(f"dask worker {worker} cannot {what}; put it on storage every worker "
                                "and the client share")
    return len(reports)


def _dask_block(block: int, config_yaml: str, root: str, poses: np.ndarray) -> tuple[int, int, dict[str, float]]:
    """One block, run on a worker: render, label, write the part file; (block, samples, timings)."""
    from depthnav.config import GenerateConfig, from_dict
    from depthnav.generate.partial import PartialRun
    from depthnav.generate.stage import SampleGenerator, run_block

    key = (config_yaml, threading.get_ident())
    generator = _CACHE.get(key)
    if generator is None:
        generator = _CACHE[key] = SampleGenerator(from_dict(GenerateConfig, yaml.safe_load(config_yaml)), poses)
    return run_block(generator, PartialRun(Path(root)), block)


def run_blocks(client: Any, config_yaml: str, root: Path, poses: np.ndarray,
               blocks: list[int]) -> Iterator[tuple[int, int, dict[str, float]]]:
    """Every block of ``blocks`` as a task; their results as they finish."""
    from dask.distributed import as_completed

    shared = client.scatter(poses, broadcast=True)
    futures = client.map(_dask_block, blocks, config_yaml=config_yaml, root=str(root), poses=shared, pure=False,
                         retries=2)
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.cancel(futures)


def _dask_episode(spec: Any, config_yaml: str, world_yaml: str, models: dict[str, str]) -> tuple[Any, Any]:
    """One navigation episode, run on a worker: (spec, result)."""
    import warnings

    from depthnav.config import GenerateConfig, NavigateConfig, from_dict
    from depthnav.navigate.runner import EpisodeRunner

    key = (config_yaml + world_yaml + repr(sorted(models.items())), threading.get_ident())
    runner = _CACHE.get(key)
    if runner is None:
        warnings.simplefilter("ignore", FutureWarning)  # TorchScript's deprecation, as in the pool
        runner = _CACHE[key] = EpisodeRunner(from_dict(NavigateConfig, yaml.safe_load(config_yaml)),
                                             from_dict(GenerateConfig, yaml.safe_load(world_yaml)),
                                             {h: Path(p) for h, p in models.items()})
    return runner.run(spec)


def run_episodes(client: Any, config_yaml: str, world_yaml: str, models: dict[str, str],
                 specs: list[Any]) -> Iterator[tuple[Any, Any]]:
    """Every episode of ``specs`` as a task; (spec, result) in episode order."""
    futures = client.map(_dask_episode, specs, config_yaml=config_yaml, world_yaml=world_yaml, models=models,
                         pure=False, retries=2)
    try:
        for future in futures:
            yield future.result()
    finally:
        client.cancel(futures)
