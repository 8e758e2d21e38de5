"""Bad input is one line naming the fix (DepthnavError), an exception on the loop's thread is
raised by the step that waits on it, and the package without Gymnasium names the extra."""

import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import depthnav.envs  # noqa: F401
from depthnav.envs import DepthnavEnv
from depthnav.errors import DepthnavError
from depthnav.navigate.local import Plan


def _one_line(excinfo, pattern: str) -> None:
    message = str(excinfo.value)
    assert "\n" not in message and pattern in message, message


@pytest.mark.parametrize("make, pattern", [
    (lambda: DepthnavEnv(world="moon"), "unknown world 'moon'"),
    (lambda: gymnasium.make("depthnav/World-v0", world="nowhere.yaml"), "world file nowhere.yaml does not exist"),
    (lambda: gymnasium.make("depthnav/World-v0"), "world=FILE.yaml"),
    (lambda: gymnasium.make("depthnav/Forest-v0", world="sector_dense"), "depthnav/World-v0"),
    (lambda: gymnasium.make("depthnav/Forest-v0", speed=1.0), "takes no keyword 'speed'"),
    (lambda: gymnasium.make("depthnav/Forest-v0", reward={"sucess": 5.0}), "unknown config key 'reward.sucess'"),
    (lambda: gymnasium.make("depthnav/Forest-v0", reward={"collision": -1.0}), "reward.collision must not be negative"),
    (lambda: gymnasium.make("depthnav/Forest-v0", knowledge="lidar"), "knowledge must be one of"),
    (lambda: gymnasium.make("depthnav/Forest-v0", action="jump"), "action must be one of"),
    (lambda: gymnasium.make("depthnav/Forest-v0", overrides=["planner.nothing=1"]), "planner.nothing"),
    (lambda: gymnasium.make("depthnav/Forest-v0", overrides="seed=1"), "list of key=value strings"),
    (lambda: gymnasium.make("depthnav/Forest-v0", overrides=["world=sector_dense"]), "drop world=..."),
    (lambda: gymnasium.make("depthnav/SectorDense-v0", barrels=5), "barrels= is the forest's"),
    (lambda: gymnasium.make("depthnav/Forest-v0", barrels=[200]), "cannot place 200 barrels"),
    (lambda: gymnasium.make("depthnav/Forest-v0", model="missing.onnx"), "missing.onnx"),
])
def test_bad_settings_are_one_line(make, pattern):
    with pytest.raises(DepthnavError) as excinfo:
        make()
    _one_line(excinfo, pattern)


def test_bad_actions_resets_and_order_are_one_line():
    angles = gymnasium.make("depthnav/Forest-v0").unwrapped
    velocity = gymnasium.make("depthnav/Forest-v0", action="velocity").unwrapped
    world = gymnasium.make("depthnav/World-v0", world="configs/worlds/indoor.yaml").unwrapped
    try:
        with pytest.raises(DepthnavError) as excinfo:
            angles.step(3)
        _one_line(excinfo, "call reset() first")
        angles.reset(seed=0)
        velocity.reset(seed=0)
        for action, pattern in ((51, "outside Discrete(51)"), (-1, "outside Discrete(51)"),
                                (2.5, "an int in 0..50"), (np.array([1, 2]), "an int in 0..50")):
            with pytest.raises(DepthnavError) as excinfo:
                angles.step(action)
            _one_line(excinfo, pattern)
        for action in ([1.0, 0.0], [0.3, 4.0], [0.3], [np.nan, 0.0], "fast"):
            with pytest.raises(DepthnavError) as excinfo:
                velocity.step(action)
            _one_line(excinfo, "outside the velocity space")
        for options, pattern in (({"episode": 3}, "unknown reset option 'episode'"),
                                 ({"scene": -1}, "non-negative int"), ({"scene": 22}, "episodes 0..21"),
                                 ({"barrels": 5}, "is for the forest")):
            with pytest.raises(DepthnavError) as excinfo:
                world.reset(options=options)
            _one_line(excinfo, pattern)
        angles.step(25)  # still running after the refusals
    finally:
        for env in (angles, velocity, world):
            env.close()


def test_an_exception_in_the_loop_is_raised_by_the_step_and_the_next_reset_works():
    env = gymnasium.make("depthnav/Forest-v0").unwrapped
    try:
        env.reset(seed=0)
        broken = Plan(np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((1, 5, 2)), 0)  # poses without a heading
        with pytest.raises(AssertionError):
            env.step_plan(broken)
        with pytest.raises(DepthnavError, match="call reset"):
            env.step(25)
        env.reset(seed=0)
        env.step(25)
    finally:
        env.close()
    assert env._thread is None


def test_the_package_without_gymnasium_names_the_extra():
    code = "import sys; sys.modules['gymnasium'] = None; import depthnav.envs"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last == "ImportError: depthnav.envs needs Gymnasium: pip install 'depthnav[gym]'", proc.stderr
