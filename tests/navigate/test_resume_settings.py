"""`navigate --resume` keeps the finished rows only for the same settings files: a sensor-noise
file, a world file or a model file edited since the interrupted run is refused with one line
naming it (the reliability issue's settings-identity part)."""

from __future__ import annotations

from pathlib import Path

import yaml

from conftest import assert_one_line_error, cli

FAST = ("navigate", "--knowledge", "perception", "--set", "planner.exhaustive.angles=20", "--set", "timeout=2", "--set", "stuck_time=1",
        "--set", "record_states=false")
FOREST = ("--scenes", "2", "--barrels", "3", "--planners", "exhaustive")
"""Two short episodes in the barrel forest."""
WORLD = ("name: room\nbounds: {x: [0, 6], y: [0, 6]}\nobjects:\n  - {kind: cylinder, x: 3, y: 3.6, radius: 0.2, "
         "height: 0.5}\nepisodes:\n  - {start: [1, 1, 0], goal: [5, 5]}\n  - {start: [1, 5, 0], goal: [5, 1]}\n")


def _interrupted_run(out: Path, *args: str) -> None:
    """A complete run of ``args`` in ``out`` cut back to what an interrupted one leaves: the
    settings files and one finished row in ``episodes.csv.partial``."""
    proc = cli(*FAST, *args, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = (out / "episodes.csv").read_text().splitlines(keepends=True)
    assert len(rows) == 3
    (out / "episodes.csv").unlink()
    (out / "episodes.csv.partial").write_text("".join(rows[:2]))


def _refused(out: Path, what: str, path: Path, *args: str) -> None:
    assert_one_line_error(cli(*FAST, *args, "--out", str(out), "--resume"),
                          f"{what} {path} changed since the interrupted run in {out}; restore it, or pass "
                          "--overwrite to start over")


def test_an_edited_sensor_noise_file_is_refused_by_name(tmp_path):
    noise = tmp_path / "noise.yaml"
    noise.write_text("preset: kinect\n")
    out = tmp_path / "nav"
    _interrupted_run(out, *FOREST, "--sensor-noise", str(noise))
    recorded = yaml.safe_load((out / "run.yaml").read_text())["files"]["sensor_noise"]
    assert recorded["path"] == str(noise) and len(recorded["sha256"]) == 64
    noise.write_text("preset: kinect\nhole_rate: 0.05\n")
    _refused(out, "sensor_noise file", noise, *FOREST, "--sensor-noise", str(noise))
    assert (out / "episodes.csv.partial").read_text().count("\n") == 2  # nothing was added to the kept rows
    noise.write_text("preset: kinect\n")  # restored: the run finishes
    done = cli(*FAST, *FOREST, "--sensor-noise", str(noise), "--out", str(out), "--resume")
    assert done.returncode == 0, done.stderr
    assert (out / "episodes.csv").read_text().count("\n") == 3


def test_an_edited_world_file_is_refused_by_name(tmp_path):
    world = tmp_path / "room.yaml"
    world.write_text(WORLD)
    out = tmp_path / "nav"
    _interrupted_run(out, "--world", str(world), "--planners", "exhaustive")
    world.write_text(WORLD.replace("x: 3, y: 3.6", "x: 3.2, y: 3.6"))
    _refused(out, "world file", world, "--world", str(world), "--planners", "exhaustive")


def test_a_preset_sensor_noise_leaves_run_yaml_as_it_was(tmp_path):
    out = tmp_path / "nav"
    proc = cli(*FAST, "--scenes", "1", "--barrels", "3", "--planners", "exhaustive", "--sensor-noise", "kinect",
               "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert set(yaml.safe_load((out / "run.yaml").read_text())) == {"planners", "k_sweep", "models", "model_sha256"}


def test_an_edited_model_file_is_refused_by_name(tmp_path, compact_runs):
    model = tmp_path / "cf.pt"
    model.write_bytes(compact_runs.model("collision_free").read_bytes())
    out = tmp_path / "nav"
    args = ("--model", str(model), "--planners", "learned_to_goal", "--scenes", "2", "--barrels", "3")
    _interrupted_run(out, *args)
    model.write_bytes(model.read_bytes() + b"\0")  # another file at the same path
    _refused(out, "model file", model, *args)


def test_an_interrupt_while_the_report_is_written_leaves_a_run_that_resumes(tmp_path, monkeypatch):
    """A signal after the last episode, while the summary and charts are written: the run is
    not complete yet (no episodes.csv), and --resume writes the report and completes it, with
    the rows of an uninterrupted run (states.h5 already gathered is kept)."""
    from depthnav.navigate import report

    args = (*FAST[:-2], *FOREST)  # with recorded states
    whole = cli(*args, "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    write_report = report.write_report

    def interrupted(rows, out):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(report, "write_report", interrupted)
        stopped = cli(*args, "--out", str(tmp_path / "run"))
    assert stopped.returncode == 130 and "--resume" in stopped.stderr.splitlines()[-1]
    run = tmp_path / "run"
    assert not (run / "episodes.csv").exists() and (run / "episodes.csv.partial").is_file()
    assert report.write_report is write_report
    resumed = cli(*args, "--out", str(run), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (run / "states.h5").is_file() and (run / "summary.json").is_file()

    def rows(path: Path) -> list[dict[str, str]]:
        import csv
        with open(path, newline="") as fh:
            return [{k: v for k, v in r.items() if "_ms_" not in k and k != "warmup_s"} for r in csv.DictReader(fh)]
    assert rows(run / "episodes.csv") == rows(tmp_path / "whole" / "episodes.csv")
