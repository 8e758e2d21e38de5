"""Success rates of policies on a depthnav environment: a depthnav planner
(:class:`~depthnav.envs.policy.PlannerPolicy`) or a Stable-Baselines3 agent (``--ppo FILE.zip``,
acting deterministically on the image it was trained on, :class:`~depthnav.envs.wrappers.FiniteDepth`),
each over the same forest episodes: navigate's scenes 0..N-1 of ``--barrels`` barrels and run
seed ``--seed`` (scenes a training run at another seed never drove), with 95 % Wilson intervals.

Run it as ``python -m depthnav.envs.evaluate (--planner NAME | --ppo FILE.zip) [--model FILE]
[--episodes N] [--barrels B] [--seed S] [--json OUT.json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Callable

import gymnasium

from depthnav.envs.env import DepthnavEnv
from depthnav.envs.policy import PlannerPolicy
from depthnav.envs.wrappers import FiniteDepth
from depthnav.errors import DepthnavError
from depthnav.navigate.report import wilson
from depthnav.paths import require_input_file

Episode = Callable[[dict[str, Any]], dict[str, Any]]
"""Drives one episode (reset options) to its end; returns the last info."""


def planner_episodes(env: DepthnavEnv, planner: str, model: Path | None) -> Episode:
    policy = PlannerPolicy(env, planner, model=model)
    return lambda options: policy.run_episode(options=options)


def agent_episodes(env: DepthnavEnv, agent_file: Path) -> Episode:
    """A Stable-Baselines3 agent's episodes (PPO's file), on the pooled finite image it was trained on."""
    from stable_baselines3 import PPO

    agent = PPO.load(str(require_input_file(agent_file, "agent file", "train one with examples/ppo_forest.py",
                                            "give the ppo.zip it wrote")), device="cpu")
    height = agent.observation_space["depth"].shape[0]  # type: ignore[index]
    wrapped = FiniteDepth(env, pool=env.settings.embodiment.camera.height // height)

    def episode(options: dict[str, Any]) -> dict[str, Any]:
        obs, info = wrapped.reset(options=options)
        done = False
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = wrapped.step(action)
            done = terminated or truncated
        return info

    return episode


def evaluate(episode: Episode, barrels: int, episodes: int) -> dict[str, Any]:
    """Outcomes, success rate and its 95 % Wilson interval over scenes 0..episodes-1."""
    outcomes, times = [], []
    start = time.perf_counter()
    for scene in range(episodes):
        info = episode({"barrels": barrels, "scene": scene})
        outcomes.append(info["outcome"])
        times.append(info["time"])
    wins = outcomes.count("SUCCEEDED")
    lo, hi = wilson(wins, episodes)
    return {"episodes": episodes, "successes": wins, "success_rate": wins / episodes, "wilson95": [lo, hi],
            "outcomes": dict(Counter(outcomes)), "mean_time_s": sum(times) / episodes,
            "wall_seconds": round(time.perf_counter() - start, 1), "per_episode": outcomes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--planner", help="A depthnav planner (learned_to_goal, exhaustive, ...).")
    who.add_argument("--ppo", type=Path, help="A Stable-Baselines3 PPO agent (examples/ppo_forest.py's ppo.zip).")
    parser.add_argument("--model", type=Path, default=None, help="Model file: the embodiment, and the learned planners' network.")
    parser.add_argument("--episodes", type=int, default=20, help="Forest scenes 0..N-1.")
    parser.add_argument("--barrels", type=int, default=5, help="Barrels per scene.")
    parser.add_argument("--seed", type=int, default=1, help="navigate's run seed of the scenes.")
    parser.add_argument("--json", type=Path, default=None, help="Also write the figures here.")
    args = parser.parse_args(argv)
    try:
        if args.episodes < 1:
            raise DepthnavError(f"--episodes must be at least 1; got {args.episodes}")
        env = gymnasium.make("depthnav/Forest-v0", model=args.model, barrels=args.barrels,
                             overrides=[f"seed={args.seed}"], expert=False)
        base = env.unwrapped
        assert isinstance(base, DepthnavEnv)
        episode = (planner_episodes(base, args.planner, args.model) if args.planner
                   else agent_episodes(base, args.ppo))
        figures = evaluate(episode, args.barrels, args.episodes)
        env.close()
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    name = args.planner or f"ppo {args.ppo}"
    lo, hi = figures["wilson95"]
    print(f"{name}: {figures['successes']}/{args.episodes} succeeded, {100 * figures['success_rate']:.0f} % "
          f"[{100 * lo:.0f}, {100 * hi:.0f}] (95 % Wilson), outcomes {figures['outcomes']}; forest, "
          f"{args.barrels} barrels, scenes 0..{args.episodes - 1}, seed {args.seed}")
    if args.json is not None:
        command = "python -m depthnav.envs.evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
        args.json.write_text(json.dumps({"policy": name, "command": command, "model": str(args.model), **figures},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
