"""The model file is the single source of truth for the robot, camera and trajectories that
navigation uses: a model trained on a wider, slower robot is navigated as that robot."""

import csv
import json

import pytest

from conftest import ROOT, assert_one_line_error, cli, tiny_config, train_config
from depthnav.deploy.export import export
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate
from depthnav.learn.train import train
from depthnav.navigate.models import resolve_models

EMBODIMENT = {"robot__radius": 0.25, "trajectory__speed": 0.4}


@pytest.fixture(scope="module")
def wide_slow_model(tmp_path_factory):
    """A compact collision-free model trained on data generated with robot.radius=0.25 and
    trajectory.speed=0.4, exported to TorchScript."""
    root = tmp_path_factory.mktemp("wide_slow")
    generate(tiny_config(samples=20, **EMBODIMENT), root / "train.h5", progress=False)
    generate(tiny_config(samples=10, split="test", **EMBODIMENT), root / "val.h5", progress=False)
    train(train_config(arch="compact", epochs=1), root / "train.h5", root / "val.h5", root / "run", progress=False)
    export(root / "run" / "best.pt", root / "model.pt", "torchscript")
    return root / "model.pt"


def _episodes(out):
    with open(out / "episodes.csv") as fh:
        return {r["knowledge"]: r for r in csv.DictReader(fh)}


def test_navigation_takes_robot_and_trajectory_from_the_model(tmp_path, wide_slow_model):
    setup, warnings = resolve_models([wide_slow_model], [], force=False)
    assert setup.embodiment.robot.radius == 0.25 and setup.embodiment.trajectory.speed == 0.4 and not warnings
    base = ["navigate", "--model", str(wide_slow_model), "--planners", "exhaustive", "--barrels", "0",
            "--scenes", "1", "--renderer", "raycast"]
    proc = cli(*base, "--out", str(tmp_path / "model"))
    assert proc.returncode == 0, proc.stderr
    embodiment = (tmp_path / "model" / "embodiment.yaml").read_text()
    assert "radius: 0.25" in embodiment and "speed: 0.4" in embodiment
    # The same run with the paper's 0.5 m/s forced in: the model's 0.4 m/s trajectories take longer
    # to cover the 8 m, by about the speed ratio (1.25).
    fast = cli(*base, "--out", str(tmp_path / "fast"), "--set", "trajectory.speed=0.5", "--force")
    assert fast.returncode == 0, fast.stderr
    slow, quick = _episodes(tmp_path / "model"), _episodes(tmp_path / "fast")
    for knowledge in ("perception", "costmap"):
        assert slow[knowledge]["outcome"] == quick[knowledge]["outcome"] == "SUCCEEDED"
        assert float(slow[knowledge]["time_s"]) > 1.15 * float(quick[knowledge]["time_s"])


def test_an_embodiment_key_set_against_the_model_is_refused_unless_forced(tmp_path, wide_slow_model):
    base = ["navigate", "--model", str(wide_slow_model), "--planners", "learned_to_goal", "--barrels", "0",
            "--scenes", "1", "--renderer", "raycast", "--set", "robot.radius=0.3"]
    refused = cli(*base, "--out", str(tmp_path / "refused"))
    assert_one_line_error(refused, "robot.radius comes from the model")
    assert "--force" in refused.stderr and not (tmp_path / "refused").exists()
    forced = cli(*base, "--out", str(tmp_path / "forced"), "--force")
    assert forced.returncode == 0, forced.stderr
    assert "warning: overriding the model's robot.radius=0.3 (model: 0.25)" in forced.stderr
    assert "robot.radius=0.3 (model: 0.25)" in (tmp_path / "forced" / "provenance.json").read_text()
    assert "radius: 0.3" in (tmp_path / "forced" / "embodiment.yaml").read_text()
    shape = cli(*base[:-2], "--set", "camera.width=160", "--out", str(tmp_path / "shape"), "--force")
    assert_one_line_error(shape, "camera.width cannot be overridden: the model's input or output shape")


def test_two_models_for_different_embodiments_are_refused(tmp_path, wide_slow_model, tiny_dataset, tiny_val,
                                                          compact_runs):
    compact_runs.copy("best_angle", tmp_path / "run")  # as train(compact, best_angle, epochs=1) into it
    paper = compact_runs.model("best_angle")  # its best.pt exported to TorchScript
    with pytest.raises(DepthnavError, match=r"trained for different embodiments \(robot.radius 0.25 vs 0.178"):
        resolve_models([wide_slow_model, paper], [], force=False)
    # evaluate takes the embodiment from the checkpoint too: data of the wide, slow robot is refused...
    wide_val = wide_slow_model.parent / "val.h5"
    refused = cli("evaluate", "--checkpoint", str(tmp_path / "run" / "best.pt"), "--data", str(wide_val))
    assert_one_line_error(refused, "was generated for another embodiment")
    assert "robot.radius 0.178 vs 0.25" in refused.stderr and "trajectory.speed 0.5 vs 0.4" in refused.stderr
    forced = cli("evaluate", "--checkpoint", str(tmp_path / "run" / "best.pt"), "--data", str(wide_val),
                 "--force", "--json", str(tmp_path / "eval.json"))
    assert forced.returncode == 0 and forced.stderr.startswith("warning: ")
    assert "robot.radius" in json.loads((tmp_path / "eval.json").read_text())["forced_embodiment_mismatches"][0]
    # ...and train refuses a held-out file of another embodiment.
    mixed = cli("train", "--data", str(tiny_dataset), "--val", str(wide_val), "--out", str(tmp_path / "mixed"),
                "--arch", "compact", "--epochs", "1")
    assert_one_line_error(mixed, "were generated for different embodiments")
    assert "or pass --force" in mixed.stderr and not (tmp_path / "mixed").exists()
    both = cli("train", "--data", str(tiny_dataset), "--val", str(wide_val), "--out", str(tmp_path / "both"),
               "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--arch", "compact", "--epochs", "1",
               "--force")
    assert both.returncode == 0, both.stderr
    assert "warning: " in both.stderr and "trained anyway (--force" in both.stderr
    from depthnav.learn.checkpoint import load_checkpoint

    recorded = load_checkpoint(tmp_path / "both" / "best.pt")["provenance"]["forced_mismatches"]
    assert "robot.radius 0.178 vs 0.25" in recorded[0]
    # export's parity check on data of another embodiment: refused, or warned with --force.
    ckpt = str(tmp_path / "run" / "best.pt")
    assert_one_line_error(cli("export", "--checkpoint", ckpt, "--out", str(tmp_path / "x.pt"), "--data",
                              str(wide_val)), "or pass --force")
    parity = cli("export", "--checkpoint", ckpt, "--out", str(tmp_path / "x.pt"), "--data", str(wide_val),
                 "--force")
    assert parity.returncode == 0 and "used for the parity check anyway" in parity.stderr
