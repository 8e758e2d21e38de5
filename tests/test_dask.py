"""`generate --dask`: a local cluster and a real scheduler with worker processes started from the
command line on loopback, one of them killed by its PID mid-run; the workers write the shard files,
and the file of virtual datasets over them equals the process pool's one file, array for array."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from conftest import assert_one_line_error, assert_same_arrays, cli, tiny_config
from depthnav.config import dump_yaml
from depthnav.errors import DepthnavError
from depthnav.generate.assemble import run_provenance, trajectory_family
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.shards import ShardLayout, shard_dir, shard_worker
from depthnav.generate.stage import SampleGenerator, _manifest, generate

pytest.importorskip("distributed")
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def pool_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pool") / "pool.h5"
    generate(tiny_config(samples=120), out, workers=2, progress=False)
    return out


def _shard_writers(out: Path) -> set[int]:
    """The PIDs that wrote the shard files of the sharded dataset ``out``."""
    pids = set()
    for shard in shard_dir(out).iterdir():
        with h5py.File(shard) as f:
            pids.add(int(json.loads(f.attrs["provenance"])["written_by"].rpartition(":")[2]))
    return pids


def test_a_local_cluster_writes_the_pools_file_and_resumes_the_pools_parts(tmp_path, pool_file):
    out = tmp_path / "local.h5"
    run = generate(tiny_config(samples=120), out, progress=False, dask="local:2", shard_size=30)
    assert_same_arrays(out, pool_file)  # every array: depth, scene, labels, the merged stats
    with h5py.File(out) as f:
        assert f["depth"].is_virtual and len(json.loads(f.attrs["shards"])) == 4
    assert len(list(shard_dir(out).iterdir())) == 4 and os.getpid() not in _shard_writers(out)  # the workers wrote them
    assert run.timings["shards"] > 0 and not partial_dir(out).exists()
    # A run the pool began (its parts kept), finished on dask.
    half = tmp_path / "half.h5"
    parts = PartialRun(partial_dir(half))
    parts.create(_manifest(tiny_config(samples=120)))
    maker = SampleGenerator(tiny_config(samples=120))
    for block in range(6):  # the first half of the blocks, as an interrupted pool run leaves them
        parts.write_block(block, maker.block(block))
    result = generate(tiny_config(samples=120), half, progress=False, resume=True, dask="local:2")
    assert result.blocks_reused == 6
    assert_same_arrays(half, pool_file)


@pytest.fixture
def cluster():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as running:
        yield running.scheduler_address


def _interrupted_dask_run(out: Path, cfg, blocks: range, shards: int) -> PartialRun:
    """The partial run a dask run leaves when stopped: the parts of ``blocks`` and, of those, the
    first ``shards`` shards of 30 samples written (by the real shard worker, run here)."""
    parts = PartialRun(partial_dir(out))
    parts.create(_manifest(cfg))
    maker = SampleGenerator(cfg)
    for block in blocks:
        parts.write_block(block, maker.block(block))
    layout = ShardLayout.of(cfg, out, 30, parts.identity)
    family = trajectory_family(cfg, maker.poses)
    worker = shard_worker(dump_yaml(cfg), str(parts.root), layout, family, run_provenance(cfg), str(shard_dir(out)))
    for shard in range(shards):
        worker((shard, []))
    return parts


def test_an_interrupted_dask_run_resumes_from_its_shards_and_overwrite_replaces_them(tmp_path, pool_file, cluster):
    cfg = tiny_config(samples=120)
    out = tmp_path / "resumed.h5"
    parts = _interrupted_dask_run(out, cfg, range(5), shards=1)  # shard 0 (blocks 0-2) written, blocks 3-4 kept
    kept = next((parts.root / "resumed.shards").iterdir())
    assert not parts.block_path(0).exists() and parts.block_path(3).exists()  # a written shard's parts go
    before = kept.stat().st_mtime_ns
    result = generate(cfg, out, progress=False, resume=True, dask=cluster, shard_size=30)
    assert result.blocks_reused == 5
    assert_same_arrays(out, pool_file)
    assert (shard_dir(out) / kept.name).stat().st_mtime_ns == before  # reused, not written again
    old = {p.name for p in shard_dir(out).iterdir()}
    generate(cfg, out, progress=False, overwrite=True, dask=cluster, shard_size=60)
    new = {p.name for p in shard_dir(out).iterdir()}
    assert len(new) == 2 and not new & old  # the old shards are deleted once the new file is in
    assert_same_arrays(out, pool_file)
    # A worker that cannot write the shards stops the run with one line; the partial run is kept.
    blocked = tmp_path / "blocked.h5"
    parts = _interrupted_dask_run(blocked, cfg, range(0), shards=0)
    (parts.root / "blocked.shards").write_text("not a directory")
    with pytest.raises(DepthnavError, match=r"^dask worker on \S+ cannot write shard \d under .*blocked.h5.partial .*"
                                            r"--out must be on storage every worker and the client share"):
        generate(cfg, blocked, progress=False, resume=True, dask=cluster, shard_size=30)
    assert not blocked.exists() and parts.exists


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def test_a_real_scheduler_survives_a_killed_worker(tmp_path, pool_file, monkeypatch):
    sched_file = tmp_path / "scheduler.json"
    procs = [_start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path / "scheduler.log")]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(2):  # no nanny: each worker is one process, killed below by its PID
            procs.append(_start([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                                 "--no-dashboard", "--name", f"w{i}"], tmp_path / f"worker{i}.log"))
        out = tmp_path / "remote.h5"
        run = subprocess.Popen([str(BIN / "depthnav"), "generate", "--config", "configs/generate_tiny.yaml",
                                "--samples", "120", "--out", str(out), "--dask", address],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=Path(__file__).resolve().parents[1])
        parts = tmp_path / "remote.h5.partial"
        while run.poll() is None and time.monotonic() < deadline + 120:
            if parts.is_dir() and any(parts.glob("block_*")):
                break
            time.sleep(0.05)
        os.kill(procs[1].pid, signal.SIGKILL)  # a worker dies mid-run; its tasks go to the other
        stdout, stderr = run.communicate(timeout=300)
        assert run.returncode == 0, stderr[-2000:]
        assert procs[1].wait(timeout=10) == -signal.SIGKILL
        assert_same_arrays(out, pool_file)
        # The workers' version, commit and config are checked; the output must be visible to them.
        from depthnav.config import GenerateConfig, dump_yaml
        from depthnav.engines import DaskEngine, Probe, config_digest, dask_client
        from depthnav.engines import cluster

        with dask_client(address) as client:
            cfg = dump_yaml(tiny_config(samples=120))
            engine = DaskEngine(client)
            probe = Probe(config_digest, (GenerateConfig, cfg), writes=tmp_path)
            assert engine.check(probe) == 1
            with pytest.raises(DepthnavError, match=r"dask worker tcp://.* cannot write /nonexistent/run"):
                engine.check(Probe(config_digest, (GenerateConfig, cfg), writes=Path("/nonexistent/run")))
            with pytest.raises(DepthnavError, match=r"dask worker tcp://.* cannot read /nonexistent/manifest.json; "
                                                    r"put it on storage every worker and the client share"):
                engine.check(Probe(config_digest, (GenerateConfig, cfg), writes=tmp_path,
                                   reads=(Path("/nonexistent/manifest.json"),)))
            real = cluster._identity
            monkeypatch.setattr(cluster, "_identity", lambda f, a: {**real(f, a), "version": "9.9"})
            with pytest.raises(DepthnavError, match=r"dask worker tcp://\S+ has another depthnav version \(0\.1\.0\) "
                                                    r"than this client \(9\.9\)"):
                engine.check(probe)  # only this (client) process sees the patch
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def test_an_unreachable_scheduler_fails_in_seconds_with_one_line(tmp_path):
    assert_one_line_error(cli("generate", "--config", "configs/generate_tiny.yaml", "--samples", "10", "--out",
                              str(tmp_path / "y.h5"), "--dask", "slurm"), "must be local, local:N or tcp://")
    started = time.monotonic()  # in this process, dask already imported: the time is the wait itself
    proc = cli("generate", "--config", "configs/generate_tiny.yaml", "--samples", "10", "--out",
               str(tmp_path / "x.h5"), "--dask", "tcp://127.0.0.1:9")
    waited = time.monotonic() - started
    assert_one_line_error(proc, "cannot reach the dask scheduler at tcp://127.0.0.1:9 within 5 s")
    assert 5.0 <= waited < 8.0, waited  # the 5 s connect timeout, not a hang nor an instant give-up
    assert not (tmp_path / "x.h5").exists() and not (tmp_path / "y.h5").exists()


def test_navigation_on_a_local_cluster_gives_the_pools_episodes(tmp_path):
    from depthnav.config import GenerateConfig, NavigateConfig, load_config
    from depthnav.navigate.models import ModelSetup
    from depthnav.navigate.results import TIMING_FIELDS
    from depthnav.navigate.runner import run_navigation

    cfg = load_config(NavigateConfig, None, ["scenes=2", "barrels=[3]", "renderer=raycast", "knowledge=[costmap]"])
    setup = ModelSetup(GenerateConfig(), {})
    pool, _ = run_navigation(cfg, setup, ["exhaustive", "dwa"], tmp_path / "pool", workers=2, progress=False)
    dask, _ = run_navigation(cfg, setup, ["exhaustive", "dwa"], tmp_path / "dask", progress=False, dask="local:2")
    timing = set(TIMING_FIELDS)
    assert [{k: v for k, v in r.items() if k not in timing} for r in pool] == \
        [{k: v for k, v in r.items() if k not in timing} for r in dask]
    assert len(dask) == 4 and (tmp_path / "dask" / "episodes.csv").is_file()


def test_a_huge_dask_run_starts_at_once_and_stops_at_once(tmp_path):
    """100 million samples in blocks of one on a local cluster: the blocks go to the cluster as
    it takes them (the old client looked for each of 781 250 shards' summaries and submitted
    100 million tasks before the first ran), and SIGTERM ends the run with one line."""
    out = tmp_path / "huge.h5"
    proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", "generate", "--config",
                             "configs/generate_tiny.yaml", "--samples", "100000000", "--set", "block_size=1", "--out",
                             str(out), "--dask", "local:1"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, cwd=Path(__file__).resolve().parents[1], start_new_session=True)
    parts = partial_dir(out)
    try:
        deadline = time.monotonic() + 90  # the cluster's start, then a few blocks
        while len(list(parts.glob("block_*.npz"))) < 20:
            assert proc.poll() is None and time.monotonic() < deadline, "no blocks were written"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip() and not line.startswith("generate:")]
    assert proc.returncode == 143 and "Traceback" not in err, err[-1500:]
    assert len(lines) == 1 and lines[0].startswith("interrupted (SIGTERM): "), err[-1500:]
    assert "finished blocks are kept in" in lines[0] and not out.exists() and parts.is_dir()


_EARLY_CTRL_C = """
import signal, threading, time
from depthnav.engines.cluster import dask_client

if __name__ == "__main__":
    with dask_client("local:1") as client:
        client.loop.add_callback(time.sleep, 1.0)  # the client's event loop is busy for a second
        threading.Timer(0.2, signal.pthread_kill, (threading.main_thread().ident, signal.SIGINT)).start()
        try:
            client.nthreads()  # waits in distributed's sync(); the Ctrl-C comes before its coroutine starts
        except KeyboardInterrupt:
            print("interrupted", flush=True)
        time.sleep(1.5)  # the cancel it scheduled runs
"""


def test_a_ctrl_c_before_a_client_call_has_started_prints_nothing(tmp_path):
    # distributed's sync() then schedules a cancel that reads a future not yet assigned, and
    # tornado logged its NameError traceback above the run's closing line (seen under SIGTERM)
    script = tmp_path / "early_ctrl_c.py"
    script.write_text(_EARLY_CTRL_C)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == "interrupted\n", r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "NameError" not in r.stderr, r.stderr[-2000:]


def test_two_local_clusters_at_once_say_nothing(recwarn):
    # each scheduler's HTTP server took port 8787 by default: the second warned in four lines
    from depthnav.engines import dask_client

    with dask_client("local:1") as first, dask_client("local:1") as second:
        assert first.scheduler.address != second.scheduler.address
    assert not [w for w in recwarn if "already in use" in str(w.message)], [str(w.message) for w in recwarn]
