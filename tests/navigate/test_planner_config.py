"""Planner settings come in one section per part, each planner is built from its own section
by the registry, and the flat keys of earlier versions are refused naming their new key."""

from __future__ import annotations

import numpy as np
import pytest

from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.config.planner import PlannerConfig
from depthnav.errors import ConfigError
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.local import NEEDS_HEAD, PLANNERS, REGISTRY, make_planner

EMBODIMENT = GenerateConfig()


class Uniform:
    """A stand-in model: every angle equally confident (so the first k are taken)."""

    def __init__(self) -> None:
        from depthnav.trajectory import departure_angles

        self.angles = departure_angles(EMBODIMENT.trajectory)

    def run(self, depth: np.ndarray) -> np.ndarray:
        return np.full((len(depth), len(self.angles)), 0.5)


@pytest.mark.parametrize("flat, nested", sorted(PlannerConfig.RENAMED.items()))
def test_every_flat_key_is_refused_naming_its_new_key(flat, nested):
    with pytest.raises(ConfigError) as caught:
        load_config(NavigateConfig, None, [f"planner.{flat}=1"])
    assert str(caught.value).startswith(f"config key 'planner.{flat}' is now 'planner.{nested}'")
    section, key = nested.split(".")
    assert hasattr(getattr(PlannerConfig(), section), key)  # the new key exists


def test_a_yaml_file_with_flat_keys_is_refused(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("planner:\n  mppi_samples: 500\n")
    with pytest.raises(ConfigError, match="'planner.mppi_samples' is now 'planner.mppi.samples'"):
        load_config(NavigateConfig, path, [])


def test_each_planner_is_built_from_its_own_section():
    cfg = load_config(NavigateConfig, None, ["planner.exhaustive.angles=17", "planner.dwa.speeds=3",
                                             "planner.dwa.turn_rates=4", "planner.mppi.samples=60",
                                             "planner.learned.k=2"])
    knowledge = make_knowledge("perception", EMBODIMENT, cfg.forest.bounds, cfg.planner.costmap)
    depth = np.full((EMBODIMENT.camera.height, EMBODIMENT.camera.width), np.nan, np.float32)  # nothing in view
    knowledge.observe(depth, (0.0, 0.0, 0.0))
    checked = {}
    assert set(REGISTRY) == set(PLANNERS)
    for name in PLANNERS:
        model = Uniform() if name in NEEDS_HEAD else None
        planner = make_planner(name, cfg.planner, EMBODIMENT, knowledge, (6.0, 0.0), model, seed=1)
        assert planner.name == name and np.allclose(planner.goal, (6.0, 0.0))  # the episode's goal
        plan = planner.plan(depth, (0.0, 0.0, 0.0), 0.0, 0.0)
        assert plan is not None and len(plan.poses) > 1
        checked[name] = plan.checked
    assert checked == {"exhaustive": 17, "dwa": 12, "mppi": 61, "learned_to_goal": 3, "learned_gaussian": 2,
                       "naive": 0}
    # k is an argument: a sweep passes its own without touching the config
    swept = make_planner("learned_gaussian", cfg.planner, EMBODIMENT, knowledge, (6.0, 0.0), Uniform(), k=5)
    assert swept.plan(depth, (0.0, 0.0, 0.0), 0.0, 0.0).checked == 5 and cfg.planner.learned.k == 2
