"""The environments' benchmark: what a step costs beside what navigate costs, and what two
subprocess environments give over one.

- Step cost: the learned to-goal planner with PiPS (the learned planner's knowledge) drives the
  same forest episodes through navigate (:class:`~depthnav.navigate.runner.EpisodeRunner`, wall
  seconds per replanning of whole episodes: sensing, planning, simulation) and through the
  environment (:class:`~depthnav.envs.policy.PlannerPolicy`, wall seconds per step of whole
  episodes, reset included: the same work plus the thread hand-over, the observation, the
  reward and the expert's labels; and once more without the labels). The episodes are equal
  (the policy drives navigate's), so the ratio is the environment's overhead. The variants take
  turns episode by episode, after a warm-up round, so a busy machine slows them alike.
- Vector speed-up: transitions per second (a step of one environment, or its automatic reset) of
  ``AsyncVectorEnv`` with 2 environments (2 worker processes) against 1 environment in this
  process (``SyncVectorEnv``), every environment on the same seeded episodes and random actions
  (the episodes a fresh agent drives: short, many resets), so each does the same work.

The model is a freshly initialised compact network as an ONNX file (speed does not depend on the
weights; ``--model FILE`` takes a trained one and its embodiment). The load average is printed
before and after: the aims want a quiet machine.

Run it as ``python -m depthnav.envs.bench [--scenes N] [--barrels B] [--steps N] [--check]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv

from depthnav.bench_targets import Target, report_and_check, require_count
from depthnav.deploy.bench_export import RUNTIME_OPTIONS, runtime_model
from depthnav.deploy.modelfile import LoadedModel, load_model
from depthnav.envs.env import DepthnavEnv
from depthnav.envs.episodes import chosen_episode
from depthnav.envs.policy import PlannerPolicy
from depthnav.errors import DepthnavError
from depthnav.navigate.runner import EpisodeRunner

STEP_RATIO_LIMIT = 1.2
"""At most this many times navigate's wall time per replanning, per environment step."""
SPEEDUP_LIMIT = 1.6
"""At least this many times the transitions per second of one environment, with two."""


@dataclass
class EnvBench:
    barrels: int
    scenes: int
    steps: int
    model: str
    load: list[tuple[float, float, float]] = field(default_factory=list)
    """The load average (1, 5, 15 minutes) before and after."""
    ms: dict[str, float] = field(default_factory=dict)
    """Wall ms per replanning (navigate) or per step (the environment, with and without labels)."""
    replannings: int = 0
    rate: dict[str, float] = field(default_factory=dict)
    """Transitions per second: one environment, AsyncVectorEnv of two."""

    def targets(self) -> list[Target]:
        """Issue 24's aims: a step at most 1.2x navigate's replanning, two environments at least 1.6x one."""
        out = []
        if "navigate" in self.ms and "env" in self.ms:
            out.append(Target("env step / navigate replanning (learned to-goal, PiPS)",
                              self.ms["env"] / self.ms["navigate"], "<=", STEP_RATIO_LIMIT, "x"))
        if "1 env" in self.rate and "2 envs" in self.rate:
            out.append(Target("AsyncVectorEnv 2 envs / 1 env, transitions per second",
                              self.rate["2 envs"] / self.rate["1 env"], ">=", SPEEDUP_LIMIT, "x"))
        return out


def _timed_episode(policy: PlannerPolicy, options: dict[str, Any]) -> tuple[float, float, int]:
    """(wall seconds of a whole episode, reset included; of it, the planner's own calls; steps)."""
    t0 = time.perf_counter()
    policy.env.reset(options=options)
    planning, steps, done = 0.0, 0, False
    while not done:
        t1 = time.perf_counter()
        decision = policy.plan()
        planning += time.perf_counter() - t1
        _, _, terminated, truncated, _ = policy.base.step_plan(*decision)
        steps, done = steps + 1, terminated or truncated
    return time.perf_counter() - t0, planning, steps


def _step_costs(bench: EnvBench, model: LoadedModel, env_kwargs: dict[str, Any], rounds: int) -> None:
    """Fill ``bench.ms``: navigate and the environment (with and without the expert's labels) on
    the same episodes, taking turns; the first round warms everything up and is not counted."""
    envs = {"env": DepthnavEnv(**env_kwargs), "env, no labels": DepthnavEnv(**env_kwargs, expert=False)}
    settings = envs["env"].settings
    runner = EpisodeRunner(settings.nav, settings.embodiment, {})
    runner.models = {"collision_free": model}  # the benchmark's model stands where a run holds its files
    policies = {name: PlannerPolicy(env, "learned_to_goal", model=model) for name, env in envs.items()}
    seconds = dict.fromkeys(("navigate", *envs, "env, planner's calls excluded"), 0.0)
    counts = dict.fromkeys(seconds, 0)
    try:
        for r in range(rounds + 1):
            for scene in range(bench.scenes):
                options = {"barrels": bench.barrels, "scene": scene}
                spec = chosen_episode(settings, options).spec(settings, "learned_to_goal")
                t0 = time.perf_counter()
                _, result = runner.run(spec)
                took = {"navigate": (time.perf_counter() - t0, result.replannings)}
                for name, policy in policies.items():
                    wall, planning, steps = _timed_episode(policy, options)
                    assert steps == result.replannings, "the policy drove another episode"
                    took[name] = (wall, steps)
                    if name == "env":
                        took["env, planner's calls excluded"] = (wall - planning, steps)
                for name, (wall, n) in took.items():
                    seconds[name] += wall if r > 0 else 0.0
                    counts[name] += n if r > 0 else 0
    finally:
        for env in envs.values():
            env.close()
    bench.replannings = counts["navigate"]
    bench.ms = {name: 1000.0 * seconds[name] / max(counts[name], 1) for name in seconds}


def _rate(vector: type, env_kwargs: dict[str, Any], steps: int, count: int) -> float:
    """Transitions per second of ``count`` environments in a ``vector`` env (SyncVectorEnv: in
    this process; AsyncVectorEnv: a process each), every one on the same seeded episodes and
    random actions (so each does the same work), after their first reset."""
    venv = vector([lambda: gymnasium.make("depthnav/Forest-v0", **env_kwargs)] * count)
    try:
        single = venv.single_action_space
        single.seed(0)
        actions = [single.sample() for _ in range(steps)]
        venv.reset(seed=[0] * count)
        t0 = time.perf_counter()
        for action in actions:
            venv.step(np.array([action] * count))
        return count * steps / (time.perf_counter() - t0)
    finally:
        venv.close()


def run_benchmark(barrels: int = 5, scenes: int = 3, steps: int = 200, rounds: int = 2,
                  model: Path | None = None) -> EnvBench:
    """Both figures on ``scenes`` forest scenes of ``barrels`` barrels (``rounds`` counted rounds)
    and ``steps`` random-action steps per configuration."""
    require_count("barrels", barrels, minimum=0)
    require_count("scenes", scenes)
    require_count("steps", steps)
    require_count("rounds", rounds)
    bench = EnvBench(barrels, scenes, steps, str(model) if model else "fresh compact (onnx)")
    bench.load.append(os.getloadavg())
    with tempfile.TemporaryDirectory() as tmp:
        loaded = load_model(model, 1) if model else runtime_model("compact", "collision_free",
                                                                  RUNTIME_OPTIONS["onnx"], Path(tmp), 1)
        env_kwargs: dict[str, Any] = {"world": "forest", "barrels": barrels, "model": model}
        _step_costs(bench, loaded, env_kwargs, rounds)
    vector_kwargs = {"barrels": barrels, "model": model}
    bench.rate["1 env"] = _rate(SyncVectorEnv, vector_kwargs, steps, 1)
    bench.rate["2 envs"] = _rate(AsyncVectorEnv, vector_kwargs, steps, 2)
    bench.load.append(os.getloadavg())
    return bench


def format_report(b: EnvBench) -> str:
    load = " -> ".join("/".join(f"{x:.2f}" for x in avg) for avg in b.load)
    lines = [f"environment benchmark: forest, {b.barrels} barrels, {b.scenes} scenes, model {b.model}; "
             f"{os.cpu_count()} cores, load average (1/5/15 min) {load}",
             f"  wall ms per replanning (navigate) or step (the environment), {b.replannings} replannings each:"]
    lines += [f"    {name:<34}{ms:>8.2f}" for name, ms in b.ms.items()]
    lines.append(f"  transitions per second, random actions, {b.steps} steps per configuration:")
    lines += [f"    {name:<34}{rate:>8.1f}" for name, rate in b.rate.items()]
    lines += [f"  {t.line()}" for t in b.targets()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrels", type=int, default=5, help="Barrels per forest scene.")
    parser.add_argument("--scenes", type=int, default=3, help="Forest scenes of the step-cost comparison.")
    parser.add_argument("--rounds", type=int, default=2, help="Counted rounds of those scenes (after a warm-up).")
    parser.add_argument("--steps", type=int, default=200, help="Random-action steps per vector configuration.")
    parser.add_argument("--model", type=Path, default=None, help="A collision-free model file (default: a fresh one).")
    parser.add_argument("--check", action="store_true", help="Exit 1 when a printed target is missed.")
    args = parser.parse_args(argv)
    try:
        result = run_benchmark(args.barrels, args.scenes, args.steps, args.rounds, args.model)
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return report_and_check("envs", format_report(result), result.targets(), args.check)


if __name__ == "__main__":
    sys.exit(main())
