"""RUN/states.h5: every replanning's state and each episode's world, as a navigate run records them."""

import csv

import h5py
import numpy as np
import pytest

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.errors import DepthnavError
from depthnav.navigate.models import ModelSetup
from depthnav.navigate.runner import run_navigation
from depthnav.navigate.specs import episode_specs, spec_world
from depthnav.states import STATES_FILE, EpisodeStates, assemble, read_states, write_part


def _run(tmp_path, name, **overrides):
    cfg = NavigateConfig(barrels=[3], scenes=2, knowledge=["perception", "costmap"], **overrides)
    rows, work = run_navigation(cfg, ModelSetup(GenerateConfig(), {}), ["exhaustive", "dwa"], tmp_path / name,
                                progress=False)
    return cfg, rows, work


def test_every_replanning_is_recorded_with_its_world(tmp_path):
    cfg, rows, work = _run(tmp_path, "run")
    states = read_states(work / STATES_FILE)
    offsets = states.episodes["state_offsets"]
    assert [int(b - a) for a, b in zip(offsets[:-1], offsets[1:])] == [r["replannings"] for r in rows]
    assert list(states.episodes["planner"]) == [r["planner"] for r in rows]
    assert list(states.episodes["outcome"]) == [r["outcome"] for r in rows]
    specs = episode_specs(cfg, ["exhaustive", "dwa"], None)
    for e, spec in enumerate(specs):
        world = spec_world(cfg, GenerateConfig(), spec)
        assert np.array_equal(states.world_solids(e), world.solids)  # objects and walls
        first = offsets[e]
        assert np.array_equal(states.pose[first], world.start) and not states.velocity[first].any()
        times = states.time[offsets[e]:offsets[e + 1]]
        assert (np.diff(times) > 0).all() and times[-1] <= rows[e]["time_s"] + 1e-6
    moving = states.velocity[:, 0] > 0.1  # later replannings start from the speed the robot had
    assert moving.any() and (states.velocity[:, 0] <= GenerateConfig().robot.max_speed + 1e-9).all()
    assert not (work / "states.parts").exists()


def test_recording_can_be_turned_off(tmp_path):
    _, rows, work = _run(tmp_path, "off", record_states=False)
    assert rows and not (work / STATES_FILE).exists() and not (work / "states.parts").exists()
    with open(work / "episodes.csv") as fh:
        assert len(list(csv.DictReader(fh))) == len(rows)


def test_a_foreign_or_damaged_states_file_is_refused(tmp_path):
    with pytest.raises(DepthnavError, match="recorded no states"):
        read_states(tmp_path / STATES_FILE)
    with h5py.File(tmp_path / STATES_FILE, "w") as f:
        f.attrs["schema"] = "something.else"
    with pytest.raises(DepthnavError, match="not a complete depthnav states file"):
        read_states(tmp_path / STATES_FILE)


def _tiny_states(root):
    root.mkdir()
    rows = np.array([[0.0, 0, 0, 0, 0, 0], [1.0, 1, 0, 0, 0.5, 0]])
    for e in range(2):
        write_part(root, EpisodeStates(e, "exhaustive", "perception", "forest", "sparse", 3, e, "SUCCEEDED",
                                       np.array([8.0, 0.0]), np.ones((2, 8)), rows))
    return assemble(root, 2, {"seed": 0})


@pytest.mark.parametrize("damage, pattern", [
    (lambda f: (f.__delitem__("states/pose"), f.create_dataset("states/pose", data=np.zeros((3, 3)))),
     "states/pose has shape \\(3, 3\\), not \\(4, 3\\)"),
    (lambda f: f["episodes/state_offsets"].__setitem__(1, 9), "state offsets do not match"),
    (lambda f: f["episodes/solid_offsets"].__setitem__(1, 10**6), "solid offsets do not match"),
    (lambda f: f["solids"].__setitem__((0, 1), np.nan), "solids are not finite"),
])
def test_a_file_whose_arrays_do_not_fit_together_is_refused(tmp_path, damage, pattern):
    """Shapes, offsets (monotone, from 0 to the row count) and finiteness are checked on reading,
    so a damaged file is one line, not an IndexError or another episode's world."""
    path = _tiny_states(tmp_path / "run")
    assert read_states(path).n_states == 4
    with h5py.File(path, "r+") as f:
        damage(f)
    with pytest.raises(DepthnavError, match=pattern):
        read_states(path)
