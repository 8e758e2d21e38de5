"""depthnav's planners as policies on the environment drive navigate's own episodes: outcome,
time, path length, replannings and checks equal to `EpisodeRunner`'s (what `depthnav navigate`
runs) on the same seeds."""

import gymnasium
import pytest

import depthnav.envs  # noqa: F401
from depthnav.config import NavigateConfig
from depthnav.deploy.modelfile import load_model
from depthnav.envs import PlannerPolicy
from depthnav.errors import DepthnavError
from depthnav.navigate.runner import EpisodeRunner
from depthnav.navigate.specs import EpisodeSpec

BARRELS, SCENES, SEED = 7, 3, 2


def _navigate(planner, embodiment, models):
    cfg = NavigateConfig(barrels=[BARRELS], scenes=SCENES, seed=SEED)
    runner = EpisodeRunner(cfg, embodiment, models)
    return [runner.run(EpisodeSpec(0, planner, "perception", "sparse", BARRELS, s, cfg.planner.learned.k))[1]
            for s in range(SCENES)]


def _env(planner, **kwargs):
    env = gymnasium.make("depthnav/Forest-v0", barrels=BARRELS, overrides=[f"seed={SEED}"], **kwargs)
    policy = PlannerPolicy(env, planner, model=kwargs.get("model"))
    try:
        return [policy.run_episode(options={"barrels": BARRELS, "scene": s}) for s in range(SCENES)]
    finally:
        env.close()


def _same(results, infos):
    for result, info in zip(results, infos):
        assert (info["outcome"], info["time"], info["path_length"], info["replannings"],
                info["trajectories_checked"]) == (result.outcome, result.time, result.path_length,
                                                  result.replannings, result.trajectories_checked)


def test_the_exhaustive_planner_drives_navigates_episodes():
    embodiment = gymnasium.make("depthnav/Forest-v0").unwrapped.settings.embodiment
    _same(_navigate("exhaustive", embodiment, {}), _env("exhaustive"))


def test_the_learned_planner_with_a_model_drives_navigates_episodes(compact_runs):
    model = compact_runs.model("collision_free")
    results = _navigate("learned_to_goal", load_model(model).embodiment, {"collision_free": model})
    infos = _env("learned_to_goal", model=model)
    _same(results, infos)
    rate = sum(i["outcome"] == "SUCCEEDED" for i in infos) / SCENES
    assert rate == sum(r.outcome == "SUCCEEDED" for r in results) / SCENES


def test_a_policy_refuses_what_it_cannot_drive(compact_runs):
    env = gymnasium.make("depthnav/Forest-v0")
    try:
        with pytest.raises(DepthnavError, match="needs a collision_free model"):
            PlannerPolicy(env, "learned_to_goal")
        with pytest.raises(DepthnavError, match="unknown planner"):
            PlannerPolicy(env, "teb")
        with pytest.raises(DepthnavError, match="call env.reset"):
            PlannerPolicy(env, "exhaustive").plan()
        with pytest.raises(DepthnavError, match="best_angle model"):
            PlannerPolicy(env, "naive", model=compact_runs.model("collision_free"))
    finally:
        env.close()
