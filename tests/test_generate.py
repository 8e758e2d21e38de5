import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import ROOT, TINY, cli, tiny_config
from depthnav.dataset import CHECKERS, DEPTH, OBSTACLES, per_sample_keys, open_dataset, stored_config
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate
from depthnav.generate.partial import partial_dir
from depthnav.sensor import make_renderer


def _arrays(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][:] for k in [DEPTH, "stats/mean", "stats/std", "stats/count",
                                     "trajectories/poses", *per_sample_keys()]}


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key


def test_schema_labels_and_provenance(tiny_dataset):
    with open_dataset(tiny_dataset) as f:
        assert f.attrs["schema_version"] == 1 and f.attrs["n_samples"] == 30
        assert f[DEPTH].shape == (30, 120, 140) and f[DEPTH].dtype == np.float32
        assert f[DEPTH].compression == "gzip"
        assert f["trajectories/poses"].shape == (51, 101, 3)
        assert f["labels"].attrs["collision_free_threshold"] == 4.0
        prov = __import__("json").loads(f.attrs["provenance"])
        assert {"git_commit", "mujoco", "h5py", "version", "seed"} <= prov.keys()
        assert stored_config(f) == tiny_config(samples=30)
        for checker in CHECKERS:
            idx = f[f"labels/{checker}/last_free_index"][:]
            pose = f[f"labels/{checker}/last_free_pose"][:]
            dist = f[f"labels/{checker}/distance"][:]
            poses = f["trajectories/poses"][:]
            # The stored pose is the trajectory's pose at the stored index, its distance its norm.
            assert np.allclose(pose, poses[np.arange(51)[None, :], idx], atol=1e-6)
            assert np.allclose(dist, np.hypot(pose[..., 0], pose[..., 1]), atol=1e-6)
            assert 0.2 < (dist >= 4.0).mean() < 0.95  # both outcomes are common
        # Sample 0 is rebuilt from the file alone: its obstacles re-render to the stored image.
        cfg = stored_config(f)
        assert cfg.renderer == "analytic"  # the default
        depth = make_renderer(cfg.renderer, cfg.robot, cfg.camera, cfg.scene.n_cans).render(f[OBSTACLES][0])
        assert np.array_equal(depth, f[DEPTH][0], equal_nan=True)


def test_any_hdf5_tool_reads_the_file(tiny_dataset):
    listing = subprocess.run(["h5ls", "-r", str(tiny_dataset)], capture_output=True, text=True, check=True)
    assert "/depth" in listing.stdout and "/labels/perception/distance" in listing.stdout
    header = subprocess.run(["h5dump", "-H", "-p", "-d", "/depth", str(tiny_dataset)],
                            capture_output=True, text=True, check=True).stdout
    assert "DEFLATE" in header
    values = subprocess.run(["h5dump", "-d", "/stats/mean", "-s", "119,70", "-c", "1,1", str(tiny_dataset)],
                            capture_output=True, text=True, check=True).stdout
    assert "0.69" in values  # the floor under the bottom row's centre: 0.297 * fy / 59.5 m


def test_same_seed_same_data_for_one_and_two_workers(tmp_path, tiny_dataset):
    two = tmp_path / "two.h5"
    generate(tiny_config(samples=30), two, workers=2, progress=False)
    _assert_same(_arrays(tiny_dataset), _arrays(two))


def test_the_default_analytic_renderer_writes_raycasts_file(tmp_path, tiny_dataset):
    """analytic (the default) against MuJoCo's mj_multiRay: the same images to 1e-5 m and the
    same labels of both kinds, sample for sample."""
    ray = tmp_path / "ray.h5"
    generate(tiny_config(samples=30, renderer="raycast"), ray, workers=1, progress=False)
    a, b = _arrays(tiny_dataset), _arrays(ray)
    assert np.array_equal(a[OBSTACLES], b[OBSTACLES])
    assert np.array_equal(np.isnan(a[DEPTH]), np.isnan(b[DEPTH]))
    assert np.nanmax(np.abs(a[DEPTH] - b[DEPTH])) <= 1e-5
    for key in a:
        if key.startswith("labels/"):
            assert np.array_equal(a[key], b[key]), key


def test_train_and_test_splits_never_share_a_scene(tmp_path, tiny_dataset):
    test = tmp_path / "test.h5"
    generate(tiny_config(samples=30, split="test"), test, workers=1, progress=False)
    a, b = _arrays(tiny_dataset)[OBSTACLES], _arrays(test)[OBSTACLES]
    shared = np.isclose(a[:, None, :, :2], b[None, :, :, :2]).all(axis=(2, 3))
    assert not shared.any()


def test_resume_after_an_interruption_gives_the_uninterrupted_file(tmp_path, tiny_dataset):
    out = tmp_path / "resumed.h5"
    cfg = tiny_config(samples=30)
    generate(cfg, out, workers=1, progress=False)
    # Simulate the kill: keep the first two blocks of a partial run, drop the finished file.
    work = partial_dir(out)
    out.unlink()
    generate_partial = tiny_config(samples=30)
    from depthnav.generate.stage import SampleGenerator, _manifest
    from depthnav.generate.partial import PartialRun

    run = PartialRun(work)
    run.create(_manifest(generate_partial))
    gen = SampleGenerator(generate_partial)
    for block in (0, 2):
        run.write_block(block, gen.block(block))
    (work / "block_000001.npz").write_bytes(b"truncated")  # a damaged part is regenerated
    result = generate(cfg, out, workers=2, resume=True, progress=False)
    assert result.blocks_reused == 2
    assert not work.exists()
    _assert_same(_arrays(tiny_dataset), _arrays(out))


def test_killed_run_leaves_nothing_complete_and_a_rerun_finishes_it(tmp_path, tiny_dataset):
    out = tmp_path / "killed.h5"
    args = ["generate", "--config", str(TINY), "--samples", "30", "--out", str(out), "--set", "block_size=2"]
    proc = subprocess.Popen([sys.executable, "-m", "depthnav.cli", *args, "--samples", "400"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    work = partial_dir(out)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(work.glob("block_*.npz"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(list(work.glob("block_*.npz"))) >= 3
    assert not out.exists()
    # The same command again refuses to mix settings...
    wrong = cli(*args)
    assert wrong.returncode == 2 and "different config" in wrong.stderr
    # ...and finishes the run with its own settings.
    done = cli(*args, "--samples", "400", "--resume")
    assert done.returncode == 0, done.stderr
    assert "blocks reused" in done.stdout and not work.exists()
    with open_dataset(out) as f:
        assert f.attrs["n_samples"] == 400
        assert np.array_equal(f[DEPTH][:30], _arrays(tiny_dataset)[DEPTH], equal_nan=True)


def test_existing_output_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "x.h5"
    cfg = tiny_config(samples=5)
    generate(cfg, out, progress=False)
    with pytest.raises(DepthnavError, match="already exists; pass --overwrite"):
        generate(cfg, out, progress=False)
    generate(tiny_config(samples=7), out, overwrite=True, progress=False)
    with open_dataset(out) as f:
        assert f.attrs["n_samples"] == 7


def test_generation_does_not_import_torch(tmp_path):
    code = ("import sys; from pathlib import Path; from depthnav.cli import app; "
            "from depthnav.generate.stage import generate; from depthnav.config import GenerateConfig; "
            f"generate(GenerateConfig(samples=3, block_size=3), Path(r'{tmp_path / 't.h5'}'), progress=False); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_generate_benchmark_reports_every_stage(monkeypatch):
    """Every stage's share is the 2-worker run's own time for it, and the rates are the runs'."""
    from depthnav.generate import bench
    from depthnav.generate.bench import format_report, run_benchmark
    from depthnav.generate.stage import STAGES

    runs, others, baselines, render_only = {}, {}, {}, bench.render_only

    def generate_recorded(cfg, out, workers, progress):
        run = generate(cfg, out, workers=workers, progress=progress)
        if cfg.renderer == "raycast":
            runs[workers] = run
        else:
            others[(cfg.renderer, workers)] = run
        return run

    def render_recorded(cfg, workers):
        baselines[workers] = render_only(cfg, workers)
        return baselines[workers]

    monkeypatch.setattr(bench, "generate", generate_recorded)
    monkeypatch.setattr(bench, "render_only", render_recorded)
    report = run_benchmark(40, "raycast", TINY, baseline="analytic")
    assert set(others) == {("analytic", 2)}  # the baseline renderer's end-to-end run, 2 workers
    assert report.baseline == {"analytic": 40 / others[("analytic", 2)].seconds}
    assert report.render_only == baselines and set(baselines) == {1, 2}
    assert report.end_to_end == {w: run.samples / run.seconds for w, run in runs.items()} and set(runs) == {1, 2}
    assert all(run.samples == 40 for run in runs.values())
    timings = runs[2].timings
    assert set(timings) == {*STAGES, "assemble"} == set(report.shares)
    total = sum(timings.values())
    assert report.shares == {stage: seconds / total for stage, seconds in timings.items()}
    for stage in ("scene", "render", "perception_check", "world_check", "labels", "encode", "stats", "assemble"):
        assert timings[stage] > 0, stage  # every stage ran and was timed (noise is off: no time there)
    assert timings["noise"] < 0.01 * total
    text = format_report(report)
    for stage in (*STAGES, "assemble"):
        assert f"  {stage:<18}{100 * report.shares[stage]:6.1f} %" in text.splitlines(), stage
    assert f"{report.end_to_end[1]:>10.0f}/s{report.end_to_end[2]:>10.0f}/s" in text
    assert f"{'end to end, analytic':24}{'':>12}{report.baseline['analytic']:>10.0f}/s" in text.splitlines()
    assert [line for line in text.splitlines() if "(target " in line] == [t.line() for t in report.targets()]
