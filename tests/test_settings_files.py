"""Settings files (world files, noise files) validated like configs, and flags that mean nothing
in the chosen mode: each bad one is one line naming the file and what to fix (issue 25)."""

from pathlib import Path

import pytest

from conftest import assert_one_line_error, cli
from depthnav.config import RobotConfig
from depthnav.config.noise import noise_labels, noise_seed, resolve_noise
from depthnav.errors import ConfigError, DepthnavError
from depthnav.navigate import stage
from depthnav.navigate.worlds.world_file import load_world_file

ROBOT = RobotConfig()
EPISODE = "episodes:\n  - {start: [1, 1, 0], goal: [5, 5]}\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("kind, loader", [
    ("world file", lambda p: load_world_file(p, ROBOT, 0.05)),
    ("noise file", resolve_noise),
])
def test_an_empty_file_is_named_as_what_it_is(tmp_path, kind, loader):
    empty = _write(tmp_path, "empty.yaml", "# nothing here\n")
    with pytest.raises(DepthnavError) as info:
        loader(empty)
    message = str(info.value)
    assert message.startswith(f"{kind} {empty} is empty") and "--config" not in message


def test_a_duplicate_key_names_the_file_and_the_line_of_the_second(tmp_path):
    path = _write(tmp_path, "dup.yaml", "name: a\nbounds: {x: [0, 6], y: [0, 6]}\n" + EPISODE + "name: b\n")
    with pytest.raises(ConfigError, match=r"world file .*dup.yaml: key 'name' is given twice "
                                          r"\(the second at line 5\)"):
        load_world_file(path, ROBOT, 0.05)


def test_a_noise_preset_that_is_not_a_name_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"preset must be one of none, kinect, kinect_heavy; got \['kinect'\]"):
        resolve_noise(str(_write(tmp_path, "n.yaml", "preset: [kinect]\n")))


def test_an_object_outside_the_bounds_is_refused(tmp_path):
    path = _write(tmp_path, "w.yaml", "bounds: {x: [0, 6], y: [0, 6]}\nobjects:\n"
                                      "  - {kind: cylinder, x: 20, y: 20, radius: 0.2, height: 0.5}\n" + EPISODE)
    with pytest.raises(DepthnavError, match=r"w.yaml:3: objects\[0\] \(cylinder\) at \(20, 20\) lies outside the "
                                            r"world's bounds"):
        load_world_file(path, ROBOT, 0.05)


@pytest.mark.parametrize("goal", ["[1, 1]", "[1.2, 1.1]"])
def test_a_goal_at_or_within_tolerance_of_the_start_is_refused(tmp_path, goal):
    path = _write(tmp_path, "w.yaml", f"bounds: {{x: [0, 6], y: [0, 6]}}\nepisodes:\n  - {{start: [1, 1, 0], goal: {goal}}}\n")
    with pytest.raises(DepthnavError, match="within the goal tolerance .0.3 m.: the episode would succeed at once"):
        load_world_file(path, ROBOT, 0.05, goal_tolerance=0.3)
    if goal == "[1, 1]":  # equal to the start: refused whatever the tolerance
        with pytest.raises(DepthnavError, match="is 0 m from the start"):
            load_world_file(path, ROBOT, 0.05)
    else:  # 0.22 m apart: a goal beyond a smaller tolerance is an episode
        assert len(load_world_file(path, ROBOT, 0.05, goal_tolerance=0.1).episodes) == 1


@pytest.mark.parametrize("override, flag", [("barrels=[9]", "--barrels"), ("scenes=3", "--scenes"),
                                            ("forest.goal=[5, 0]", "--set forest.goal")])
def test_forest_settings_with_another_world_are_refused(tmp_path, override, flag):
    with pytest.raises(DepthnavError, match=f"^{flag} is the forest's; world sector_sparse has its own"):
        stage.run(None, ["world=sector_sparse", override], [], "exhaustive", tmp_path / "out", 1, None, None,
                  False, False)
    assert not (tmp_path / "out").exists()


def test_noise_seeds_are_non_negative_and_warned_about_without_noise(capsys):
    with pytest.raises(ConfigError, match="--noise-seed must be a non-negative integer; got -1"):
        noise_seed(-1, "kinect")
    assert noise_seed(None, "none") == 0 and noise_seed(3, "kinect") == 3
    assert capsys.readouterr().err == ""
    assert noise_seed(3, "none") == 3
    assert "warning: --noise-seed 3 has nothing to seed without --noise" in capsys.readouterr().err


def test_negative_noise_seeds_are_one_line_in_evaluate_and_predict(tmp_path):
    missing = str(tmp_path / "none.pt")  # refused before any file is read
    assert_one_line_error(cli("evaluate", "--checkpoint", missing, "--data", missing, "--noise", "kinect",
                              "--noise-seed", "-1"), "--noise-seed must be a non-negative integer; got -1")
    assert_one_line_error(cli("predict", str(tmp_path / "x.npy"), "--model", missing, "--noise", "kinect",
                              "--noise-seed", "-1"), "--noise-seed must be a non-negative integer; got -1")


def test_noise_files_of_one_stem_get_labels_that_differ():
    assert noise_labels(["kinect", "a/kinect.yaml", "b/kinect.yaml", "c/heavy.yaml"]) == {
        "kinect": "kinect", "a/kinect.yaml": "a/kinect.yaml", "b/kinect.yaml": "b/kinect.yaml", "c/heavy.yaml": "heavy"}


@pytest.mark.parametrize("overrides, robot_height", [(["planner.costmap.min_height=0.6"], 0.48),
                                                     (["robot.height=0.3", "planner.costmap.min_height=0.3"], 0.3)])
def test_a_marking_height_at_or_above_the_robot_is_refused(tmp_path, overrides, robot_height):
    with pytest.raises(DepthnavError, match=rf"^planner.costmap.min_height \({overrides[-1].split('=')[1]} m\) must be "
                                            rf"below the robot's height \(robot.height {robot_height:g} m\)"):
        stage.run(None, overrides, [], "exhaustive", tmp_path / "out", 1, None, None, False, False)
    assert not (tmp_path / "out").exists()


def test_a_marking_height_above_the_robot_is_one_line_in_navigate_and_the_environments(tmp_path):
    out = tmp_path / "run"
    assert_one_line_error(cli("navigate", "--planners", "exhaustive", "--set", "planner.costmap.min_height=1",
                              "--out", str(out)), "planner.costmap.min_height (1 m) must be below the robot's height")
    assert not out.exists()
    gymnasium = pytest.importorskip("gymnasium")  # the environments are the [gym] extra's
    pytest.importorskip("depthnav.envs")  # registers them
    with pytest.raises(DepthnavError, match=r"planner.costmap.min_height \(1 m\) must be below"):
        gymnasium.make("depthnav/Forest-v0", overrides=["planner.costmap.min_height=1"])


def test_a_k_sweep_without_a_learned_planner_is_refused(tmp_path):
    out = tmp_path / "out"
    assert_one_line_error(cli("navigate", "--planners", "exhaustive,dwa", "--k", "2,3", "--scenes", "1", "--barrels",
                              "3", "--out", str(out)),
                          "--k 2,3 sweeps the candidate count of the learned planners (learned_to_goal, "
                          "learned_gaussian); none of the planners to run (exhaustive, dwa) uses k")
    with pytest.raises(DepthnavError, match=r"none of the planners to run \(exhaustive, dwa, mppi\) uses k"):
        stage.run(None, [], [], "all", out, 1, "3", None, False, False)  # all: no model, no learned planner
    assert not out.exists()


def test_a_k_sweep_warns_about_the_named_planners_it_does_not_run(capsys):
    assert stage._check_sweep(None, None, "exhaustive", ["exhaustive"]) == []
    assert stage._check_sweep("2,3", [2, 3], "learned_gaussian", ["learned_gaussian"]) == []
    assert stage._check_sweep("2,3", [2, 3], "all", ["exhaustive", "learned_gaussian"]) == []  # all: the sweep's own
    assert stage._check_sweep("2,3", [2, 3], "exhaustive,dwa,learned_gaussian",
                              ["exhaustive", "dwa", "learned_gaussian"]) == [
        "warning: --k 2,3 runs the k sweep of the learned planners only; exhaustive, dwa are not run (drop --k to run "
        "them)"]
