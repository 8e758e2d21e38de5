"""Nothing lost, nothing silently wrong: real processes, real signals, real files.

One regression test (at least) per category of the fault issue: two runs on one output,
overwrites that are interrupted, checkpoint pairs, interrupted-run directories, faults (signals,
a full disk), meaningless values, files checked against each other, and navigate --resume.
"""

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, TINY, assert_one_line_error, cli, run_cli, tiny_config, train_config
from depthnav.errors import DepthnavError
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import SampleGenerator, _manifest, generate
from depthnav.navigate.results import TIMING_FIELDS
from depthnav.paths import OutputLock
from depthnav.states import read_states

NAV_FAST = ["--planners", "exhaustive", "--barrels", "3", "--renderer", "raycast",
            "--set", "planner.exhaustive.angles=20", "--set", "planner.dwa.turn_rates=2"]


def _default_sigint() -> None:
    # A process started from a background job inherits SIGINT as ignored, and Python keeps it so;
    # a user's Ctrl-C reaches a foreground run, so the runs under test get the default back.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "depthnav.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, preexec_fn=_default_sigint, **kwargs)


def _wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.05)


def _finish(proc: subprocess.Popen, sig: int | None = None, group: bool = False) -> tuple[int, str]:
    if sig is not None:
        os.killpg(proc.pid, sig) if group else proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def _last_line(err: str) -> str:
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip()]
    return lines[-1] if lines else ""


def _blocks(out: Path) -> list[Path]:
    return sorted(partial_dir(out).glob("block_*.npz"))


# 1. Two runs on one output -----------------------------------------------------------------------

def test_a_second_generate_on_the_same_output_is_refused_naming_the_first(tmp_path):
    out = tmp_path / "busy.h5"
    first = _start("generate", "--config", str(TINY), "--samples", "40000", "--out", str(out))
    try:
        _wait_for(lambda: bool(_blocks(out)))
        second = cli("generate", "--config", str(TINY), "--samples", "20", "--out", str(out), "--overwrite")
        assert_one_line_error(second, f"is being written by another depthnav run (PID {first.pid})")
    finally:
        code, err = _finish(first, signal.SIGINT)
    assert code == 130 and not out.exists(), err[-800:]


@pytest.mark.parametrize("command", ["train", "navigate", "export"])
def test_every_writing_command_takes_the_lock(tmp_path, tiny_dataset, tiny_val, compact_runs, command):
    out = tmp_path / ("model.pt" if command == "export" else "run")
    args = {"train": ["train", "--data", str(tiny_dataset), "--val", str(tiny_val), "--arch", "compact"],
            "navigate": ["navigate", "--scenes", "1", *NAV_FAST],
            "export": ["export", "--checkpoint", str(tmp_path / "ckpt.pt")]}[command]
    if command == "export":
        shutil.copy(compact_runs.checkpoint("collision_free"), tmp_path / "ckpt.pt")
    with OutputLock(out):  # held by this process; the command runs in another
        proc = run_cli(*args, "--out", str(out))
    assert_one_line_error(proc, f"is being written by another depthnav run (PID {os.getpid()})")
    assert not out.exists()


# 2. --overwrite never destroys the old result first ---------------------------------------------

def test_an_interrupted_generate_overwrite_keeps_the_old_file(tmp_path, tiny_dataset):
    out = tmp_path / "old.h5"
    shutil.copy(tiny_dataset, out)
    before = out.read_bytes()
    # Blocks of one sample: the first part appears within moments and hundreds are still to come
    # when Ctrl-C lands, yet the --resume below has only a few seconds' work left.
    args = ["generate", "--config", str(TINY), "--samples", "400", "--set", "block_size=1", "--out", str(out)]
    proc = _start(*args, "--overwrite")
    _wait_for(lambda: bool(_blocks(out)))
    code, err = _finish(proc, signal.SIGINT)
    assert code == 130 and "Traceback" not in err
    assert _last_line(err).startswith("interrupted (Ctrl-C): ") and "the old" in _last_line(err)
    assert out.read_bytes() == before
    kept = len(_blocks(out))
    assert 1 <= kept < 400
    # The advice works: --resume finishes the new file from the kept blocks and only then replaces the old.
    resumed = cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{kept} blocks reused" in resumed.stdout and out.read_bytes() != before
    assert not partial_dir(out).exists()
    from depthnav.dataset import open_dataset

    with open_dataset(out) as f:
        assert f.attrs["n_samples"] == 400
        assert np.array_equal(f["depth"][:30], _arrays(tiny_dataset)["depth"], equal_nan=True)  # the same seed


def test_an_interrupted_navigate_overwrite_keeps_the_old_directory(tmp_path):
    out = tmp_path / "nav"
    out.mkdir()
    (out / "episodes.csv").write_text("the old results\n")
    proc = _start("navigate", "--scenes", "40", *NAV_FAST, "--out", str(out), "--overwrite")
    partial = tmp_path / "nav.new" / "episodes.csv.partial"
    _wait_for(lambda: partial.is_file() and len(partial.read_text().splitlines()) >= 2)
    code, err = _finish(proc, signal.SIGINT)
    assert code == 130 and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == ["episodes.csv"]
    assert (out / "episodes.csv").read_text() == "the old results\n"
    assert "is unchanged" in _last_line(err) and "--overwrite" in _last_line(err)


# 3. Checkpoints are consistent at every instant --------------------------------------------------

def test_resume_restores_a_lost_best_checkpoint_and_leaves_no_tmp(tmp_path, tiny_dataset, tiny_val, compact_runs):
    from depthnav.learn.checkpoint import load_checkpoint
    from depthnav.learn.train import train

    out = compact_runs.copy("collision_free", tmp_path / "run")  # train(compact, epochs=1) into out
    (out / "best.pt").unlink()  # stopped between last.pt and best.pt
    (out / "last.pt.tmp").write_bytes(b"half a checkpoint")
    with pytest.raises(DepthnavError, match="already has 1 epochs; nothing to resume"):
        train(train_config(arch="compact", epochs=1), tiny_dataset, tiny_val, out, resume=True, progress=False)
    assert load_checkpoint(out / "best.pt")["epoch"] == 0 == load_checkpoint(out / "last.pt")["best_epoch"]
    assert not list(out.glob("*.tmp"))


def test_sigterm_during_training_says_what_exists(tmp_path, tiny_dataset, tiny_val):
    out = tmp_path / "run"
    proc = _start("train", "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--data", str(tiny_dataset),
                  "--val", str(tiny_val), "--out", str(out), "--arch", "compact", "--epochs", "400")
    _wait_for(lambda: (out / "last.pt").is_file() and (out / "best.pt").is_file())
    code, err = _finish(proc, signal.SIGTERM)
    assert code == 143 and "Traceback" not in err
    line = _last_line(err)
    assert line.startswith("interrupted (SIGTERM): ") and "last.pt holds epoch" in line and "--resume" in line
    assert not list(out.glob("*.tmp")) and (out / "best.pt").is_file()


def test_an_interrupt_after_the_last_epoch_was_saved_says_the_run_is_complete(tmp_path, compact_runs):
    # it said "last.pt holds epoch 0; rerun with --resume to continue", and --resume then refused:
    # "the run already has 1 epochs; nothing to resume" (a signal in the run's closing steps)
    from depthnav.learn.run_directory import kept

    out = compact_runs.copy("collision_free", tmp_path / "run")  # train(compact, epochs=1) into out
    line = kept(out, out, epochs=1)
    assert line.startswith("all 1 epochs had finished: ") and "are complete" in line and "--resume" not in line
    assert kept(out, out, epochs=4).endswith("last.pt holds epoch 0; rerun with --resume to continue")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_group_with_loader_workers_is_one_line(tmp_path, tiny_dataset, tiny_val, sig):
    """Images read from the file by two DataLoader workers: the signal reaches them too."""
    out = tmp_path / "run"
    proc = _start("train", "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--data", str(tiny_dataset),
                  "--val", str(tiny_val), "--out", str(out), "--arch", "compact", "--epochs", "400",
                  "--set", "memory_budget_mb=0", "--set", "num_workers=2", start_new_session=True)
    _wait_for(lambda: (out / "last.pt").is_file())
    code, err = _finish(proc, sig, group=True)
    assert code == (143 if sig == signal.SIGTERM else 130), err[-600:]
    assert "Traceback" not in err and "Exception ignored" not in err, err[-600:]
    assert "last.pt holds epoch" in _last_line(err)


def test_an_interrupt_before_the_first_checkpoint_says_so(tmp_path, tiny_dataset, tiny_val):
    from depthnav.errors import Interrupted
    from depthnav.learn import train as train_module

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    original = train_module.train_one_epoch
    train_module.train_one_epoch = interrupt
    try:
        with pytest.raises(Interrupted, match="no checkpoint yet"):
            train_module.train(train_config(arch="compact"), tiny_dataset, tiny_val, tmp_path / "r", progress=False)
    finally:
        train_module.train_one_epoch = original


# 4. Interrupted-run directories never mix runs ---------------------------------------------------

def _arrays(path: Path) -> dict[str, np.ndarray]:
    import h5py

    with h5py.File(path, "r") as f:
        return {k: f[k][:] for k in ("depth", "scene/obstacles", "labels/perception/distance")}


def test_parts_of_another_seed_or_damaged_parts_are_rebuilt_not_mixed(tmp_path, tiny_dataset):
    cfg = tiny_config(samples=30)
    out = tmp_path / "mixed.h5"
    other = tiny_config(samples=30, seed=7)
    foreign = PartialRun(partial_dir(out))
    foreign.create(_manifest(other))
    gen = SampleGenerator(other)
    for block in range(3):
        foreign.write_block(block, gen.block(block))
    (partial_dir(out) / "manifest.json").unlink()  # the manifest is lost; seed 7's parts remain
    generate(cfg, out, progress=False)
    reference = _arrays(tiny_dataset)
    for key, value in _arrays(out).items():
        assert np.array_equal(value, reference[key], equal_nan=True), key
    # A truncated part of the right run is detected and regenerated, with no traceback.
    out2 = tmp_path / "truncated.h5"
    run = PartialRun(partial_dir(out2))
    run.create(_manifest(cfg))
    run.write_block(1, SampleGenerator(cfg).block(1))
    part = run.block_path(1)
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    proc = cli("generate", "--config", str(TINY), "--samples", "30", "--out", str(out2), "--resume")
    assert proc.returncode == 0, proc.stderr
    for key, value in _arrays(out2).items():
        assert np.array_equal(value, reference[key], equal_nan=True), key


# 5. Faults end in one line and keep the work done ------------------------------------------------

def test_ctrl_c_to_the_whole_process_group_is_one_line_and_keeps_the_blocks(tmp_path):
    out = tmp_path / "group.h5"
    proc = _start("generate", "--config", str(TINY), "--samples", "4000", "--out", str(out), "--workers", "2",
                  start_new_session=True)
    _wait_for(lambda: len(_blocks(out)) >= 2)
    code, err = _finish(proc, signal.SIGINT, group=True)
    assert code == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err
    assert _last_line(err).startswith("interrupted (Ctrl-C): ") and "finished blocks are kept" in _last_line(err)
    assert len(_blocks(out)) >= 2 and not out.exists()


def test_a_full_disk_is_one_line_and_leaves_nothing_that_looks_complete(tmp_path):
    disk = tmp_path / "small"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        proc = cli("generate", "--config", str(TINY), "--samples", "400", "--out", str(disk / "x.h5"))
        assert_one_line_error(proc, "No space left on device", after_progress=True)
        assert "free some space" in proc.stderr
        assert not (disk / "x.h5").exists()
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_a_corrupt_depth_chunk_is_one_line_naming_the_file(tmp_path, tiny_dataset, tiny_val):
    import h5py

    bad = tmp_path / "bad.h5"
    shutil.copy(tiny_dataset, bad)
    with h5py.File(bad, "r") as f:
        info = f["depth"].id.get_chunk_info(7)
    with open(bad, "r+b") as fh:
        fh.seek(info.byte_offset + 16)
        fh.write(b"\x00garbage" * 40)
    for budget in ("4096", "0"):  # decompressed into memory, and read batch by batch
        proc = cli("train", "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--data", str(bad),
                   "--val", str(tiny_val), "--out", str(tmp_path / f"run{budget}"), "--arch", "compact",
                   "--set", f"memory_budget_mb={budget}")
        assert_one_line_error(proc, "is damaged: depth image", after_progress=True)
        assert str(bad) in proc.stderr


# 6. Values that make a run meaningless are refused ----------------------------------------------

@pytest.mark.parametrize("args, pattern", [
    (["generate", "--set", "trajectory.n_angles=1"], "trajectory.n_angles must be at least 2"),
    (["generate", "--set", "samples=100000000000000000000"], "must be at most"),
    (["generate", "--set", "trajectory.horizon=100000"], "must each be at most 100000"),
    (["generate", "--set", "trajectory.max_angle=10"], "max_angle must be in (0, pi/2]"),
    (["generate", "--set", "labels.min_check_x=-100"], "min_check_x must not be negative"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--set", "forest.goal=[0,0]"], "within goal_tolerance"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--set", "planner.score.obstacle=-3"], "planner.score.obstacle must not be negative"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--seed", "-1"], "seed must not be negative"),
    (["navigate", "--scenes", "1", *NAV_FAST[2:], "--planners", "exhaustive,exhaustive"], "exhaustive twice"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--k", "0"], "k=0 must be in 1..51"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--set", "planner.learned.k=1000"], "k=1000 must be in 1..51"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--episode", "5"], "--episode 5 is out of range"),
    (["generate", "--set", "camera.width=1", "--set", "camera.height=1"], "must be at least 16 pixels"),
    (["generate", "--set", "camera.cx=-100000"], "must lie inside the image"),
    (["generate", "--set", "samples=nan", "--samples", "5"], "both set samples"),
    (["navigate", "--scenes", "1", *NAV_FAST, "--set", "timeout=1e20"], "timeout (1e+20 s) must be at most"),
])
def test_meaningless_values_are_refused(tmp_path, args, pattern):
    out = tmp_path / ("x.h5" if args[0] == "generate" else "nav")
    proc = cli(*args, "--out", str(out))
    assert_one_line_error(proc, pattern)
    assert not out.exists()


def test_inputs_that_would_be_ignored_are_refused(tmp_path, tiny_dataset):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing here yet\n")
    assert_one_line_error(cli("generate", "--config", str(empty), "--out", str(tmp_path / "x.h5")),
                          f"config file {empty} is empty")
    assert_one_line_error(cli("inspect", str(tiny_dataset), "--index", "3"),
                          "--index 3 chooses the sample drawn to --png")
    assert_one_line_error(cli("bench", "train", "--data", str(tiny_dataset), "--arch", "compact",
                              "--batch-size", "500", "--steps", "1"), "is larger than")


@pytest.mark.parametrize("setting, pattern", [("lr=1e-300", "lr must be at least 1e-8"),
                                              ("preprocess.fill=-5", "fill (-5.0) must be a depth in [0, 20] m")])
def test_meaningless_training_values_are_refused(tmp_path, tiny_dataset, tiny_val, setting, pattern):
    proc = cli("train", "--data", str(tiny_dataset), "--val", str(tiny_val), "--out", str(tmp_path / "run"),
               "--arch", "compact", "--set", setting)
    assert_one_line_error(proc, pattern)
    assert not (tmp_path / "run").exists()


def test_two_quick_ctrl_c_still_say_what_was_kept(tmp_path):
    out = tmp_path / "twice.h5"
    proc = _start("generate", "--config", str(TINY), "--samples", "4000", "--out", str(out), "--workers", "2")
    _wait_for(lambda: len(_blocks(out)) >= 2)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    code, err = _finish(proc, signal.SIGINT)
    assert code == 130 and "Traceback" not in err
    assert "finished blocks are kept" in _last_line(err), err[-400:]


def test_a_threshold_beyond_reach_warns_in_one_line(tmp_path):
    proc = cli("generate", "--config", str(TINY), "--samples", "10", "--out", str(tmp_path / "x.h5"),
               "--set", "labels.collision_free_threshold=6", "--renderer", "raycast")
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1 and "beyond the trajectories' reach (4.96 m)" in warnings[0]


# 7. Files are checked against each other ---------------------------------------------------------

def test_resume_keeps_the_runs_settings(tmp_path, tiny_dataset, tiny_val, compact_runs):
    from depthnav.learn.train import train

    out = compact_runs.copy("collision_free", tmp_path / "run")  # train(compact, epochs=1) into out
    with pytest.raises(DepthnavError, match=r"continues the run's own settings \(dropout 0.5 in the run vs 0.1"):
        train(train_config(arch="compact", epochs=2, dropout=0.1), tiny_dataset, tiny_val, out, resume=True,
              progress=False)
    with pytest.raises(DepthnavError, match="contradict"):
        train(train_config(arch="compact", epochs=2), tiny_dataset, tiny_val, out, resume=True, overwrite=True,
              progress=False)


def test_outputs_that_would_destroy_an_input_are_refused(tmp_path, tiny_dataset, tiny_val):
    run = tmp_path / "run"
    run.mkdir()
    data = run / "train.h5"
    shutil.copy(tiny_dataset, data)
    proc = cli("train", "--data", str(data), "--val", str(tiny_val), "--out", str(run), "--arch", "compact",
               "--overwrite")
    assert_one_line_error(proc, "holds the input")
    assert data.is_file()
    before = tiny_dataset.read_bytes()
    assert_one_line_error(cli("inspect", str(tiny_dataset), "--json", str(tiny_dataset)), "should end in .json")
    json_twin = tmp_path / "d.json"
    shutil.copy(tiny_dataset, json_twin)  # an input that happens to end in .json
    assert_one_line_error(cli("inspect", str(json_twin), "--json", str(json_twin)), "is one of the inputs")
    assert_one_line_error(cli("inspect", str(tiny_dataset), "--png", str(tmp_path / "x.jpg")), "should end in .png")
    assert_one_line_error(cli("generate", "--config", str(TINY), "--out", str(tmp_path / "x.txt")),
                          "should end in .h5")
    assert tiny_dataset.read_bytes() == before


def test_damaged_or_inconsistent_datasets_are_refused(tmp_path, tiny_dataset):
    import h5py

    shapes = tmp_path / "shapes.h5"
    shutil.copy(tiny_dataset, shapes)
    with h5py.File(shapes, "r+") as f:
        del f["labels/world/distance"]
        f["labels/world/distance"] = np.zeros((30, 7), np.float32)
    assert_one_line_error(cli("inspect", str(shapes)), "labels/world/distance has shape (30, 7)")
    config = tmp_path / "config.h5"
    shutil.copy(tiny_dataset, config)
    with h5py.File(config, "r+") as f:
        f.attrs["config"] = "samples: [1, 2"
    assert_one_line_error(cli("inspect", str(config)), "its stored config cannot be read")
    stats = tmp_path / "stats.h5"
    shutil.copy(tiny_dataset, stats)
    with h5py.File(stats, "r+") as f:
        f["stats/mean"][0, 0] = np.nan
    assert_one_line_error(cli("inspect", str(stats)), "stats/mean holds NaN or infinite values")
    infinite = tmp_path / "inf.h5"
    shutil.copy(tiny_dataset, infinite)
    with h5py.File(infinite, "r+") as f:
        f["depth"][3, 10, 10] = np.inf
    from depthnav.learn.data import DepthDataset

    with pytest.raises(DepthnavError, match="hold infinite values"):
        DepthDataset(infinite, np.zeros(30)).__getitems__([1, 3])


def test_messages_name_the_real_problem(tmp_path, tiny_val):
    assert_one_line_error(cli("evaluate", "--checkpoint", str(tmp_path), "--data", str(tiny_val)),
                          "is a directory")
    assert_one_line_error(cli("inspect", str(tmp_path)), "is a directory")
    assert_one_line_error(cli("predict", f"{tiny_val}:0", "--model", str(tmp_path)), "is a directory")


def test_resume_refuses_other_training_data(tmp_path, tiny_dataset, tiny_val, compact_runs):
    from depthnav.learn.train import train

    out = compact_runs.copy("collision_free", tmp_path / "run")  # train(compact, epochs=1) into out
    other = tmp_path / "other.h5"
    generate(tiny_config(samples=20, seed=3), other, progress=False)
    with pytest.raises(DepthnavError, match=r"is not the file this run was trained on \(seed 0 vs 3"):
        train(train_config(arch="compact", epochs=2), other, tiny_val, out, resume=True, progress=False)
    own = cli("evaluate", "--checkpoint", str(out / "best.pt"), "--data", str(tiny_dataset))
    assert own.returncode == 0 and "warning: " in own.stderr and "metrics are not held-out" in own.stderr


# 8. navigate --resume ----------------------------------------------------------------------------

def _rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in csv.DictReader(fh)]


def test_navigate_resume_reuses_finished_episodes(tmp_path):
    out = tmp_path / "nav"
    args = ["navigate", "--scenes", "6", *NAV_FAST, "--set", "planner.learned.k=3"]
    proc = _start(*args, "--out", str(out), "--workers", "2")
    partial = out / "episodes.csv.partial"
    _wait_for(lambda: partial.is_file() and len(partial.read_text().splitlines()) >= 4)
    code, err = _finish(proc, signal.SIGINT)
    assert code == 130 and "--resume" in _last_line(err) and not (out / "episodes.csv").exists()
    kept = _rows(partial)
    resumed = cli(*args, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    straight = cli(*args, "--out", str(tmp_path / "straight"))
    assert straight.returncode == 0, straight.stderr
    rows = _rows(out / "episodes.csv")
    assert rows == _rows(tmp_path / "straight" / "episodes.csv") and len(rows) == 12
    assert rows[:len(kept)] == kept and not partial.exists()
    resumed_states, straight_states = (read_states(d / "states.h5") for d in (out, tmp_path / "straight"))
    for key in ("pose", "velocity", "time", "solids"):  # the kept episodes' states survived the Ctrl-C
        assert np.array_equal(getattr(resumed_states, key), getattr(straight_states, key)), key
    assert not (out / "states.parts").exists()
    again = cli(*args, "--out", str(out), "--resume")
    assert_one_line_error(again, "holds a complete run; nothing to resume")


def test_a_ctrl_c_in_the_clean_up_after_the_stage_spoke_keeps_its_line(capsys):
    """The race behind the two-quick-Ctrl-C test, made deterministic: the stage has raised its
    line about what was kept, and a second Ctrl-C lands while a context manager (its engine, its
    lock) is closing on the way out. The user still reads the stage's line, exit 130."""
    import contextlib

    import typer

    from depthnav.cli_errors import user_errors
    from depthnav.errors import Interrupted

    @contextlib.contextmanager
    def closing_engine():
        try:
            yield
        finally:
            raise KeyboardInterrupt  # the second Ctrl-C, while the engine shuts down

    @user_errors
    def generate_stage() -> None:
        with closing_engine():
            raise Interrupted("7 finished blocks are kept in out.partial; rerun the same command", "Ctrl-C")

    handlers = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), sys.unraisablehook)
    try:
        with pytest.raises(typer.Exit) as stop:
            generate_stage()
    finally:  # the CLI wrapper holds Ctrl-C for good (its process is ending); this one is not
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
        sys.unraisablehook = handlers[2]
    assert stop.value.exit_code == 130
    assert capsys.readouterr().err.strip() == ("interrupted (Ctrl-C): 7 finished blocks are kept in out.partial; "
                                               "rerun the same command")
