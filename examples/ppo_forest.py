"""Train a Stable-Baselines3 PPO agent in depthnav's barrel forest (``depthnav/Forest-v0``).

The agent picks a departure angle at every replanning (the paper's action space) from the depth
image, the goal in the robot frame and its (v, w); :class:`depthnav.envs.FiniteDepth` writes the
image's pixels without a return as the camera's range and min-pools it 4 x 4 (30 x 35) for the
policy network. Writes ``OUT/ppo.zip`` (the agent, replaced only once complete) and
``OUT/run.json`` (the settings, steps, wall time and versions).

    python examples/ppo_forest.py --steps 20000 --out data/gym/ppo --model data/models/cans.onnx

Evaluate it beside the learned planner with ``python -m depthnav.envs.evaluate`` (``make gym``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

try:
    import gymnasium
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
except ImportError as exc:
    sys.exit(f"error: this example needs {exc.name}: pip install 'depthnav[gym,learn]'")

import depthnav
import depthnav.envs  # registers the environments
from depthnav.envs import FiniteDepth
from depthnav.errors import DepthnavError


def make_env(model: str | None, barrels: list[int], pool: int) -> gymnasium.Env:
    """The forest with the model's embodiment, without the expert's labels (PPO does not read
    them), its image finite and pooled."""
    env = gymnasium.make("depthnav/Forest-v0", model=model, barrels=barrels, expert=False)
    return FiniteDepth(env, pool=pool)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="Environment steps (replannings) to train for.")
    parser.add_argument("--out", type=Path, required=True, help="Directory for ppo.zip and run.json.")
    parser.add_argument("--model", default=None, help="A model file whose robot and camera are used (default: the paper's).")
    parser.add_argument("--barrels", default="5", help="Barrel counts, e.g. 3,5,7.")
    parser.add_argument("--envs", type=int, default=1, help="Environments (more than 1: one subprocess each).")
    parser.add_argument("--n-steps", type=int, default=256, help="PPO's rollout length per environment.")
    parser.add_argument("--batch-size", type=int, default=64, help="PPO's minibatch size.")
    parser.add_argument("--pool", type=int, default=4, help="Min-pool the depth image by this factor.")
    parser.add_argument("--seed", type=int, default=0, help="Seed of the agent and of the episodes' resets.")
    args = parser.parse_args(argv)
    try:
        barrels = [int(b) for b in args.barrels.split(",")]
    except ValueError:
        barrels = []
    if args.steps < 1 or args.envs < 1 or args.pool < 1 or not barrels or min(barrels) < 0:
        print("error: --steps, --envs and --pool must be at least 1 and --barrels a list of counts, e.g. 5,7 "
              f"(got --steps {args.steps} --envs {args.envs} --pool {args.pool} --barrels {args.barrels!r})",
              file=sys.stderr)
        return 2
    try:
        make_env(args.model, barrels, args.pool).close()  # a bad model file or setting fails here, in one line
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    vec_cls = SubprocVecEnv if args.envs > 1 else DummyVecEnv
    env = make_vec_env(lambda: make_env(args.model, barrels, args.pool), n_envs=args.envs, seed=args.seed,
                       vec_env_cls=vec_cls)
    agent = PPO("MultiInputPolicy", env, n_steps=args.n_steps, batch_size=min(args.batch_size, args.n_steps * args.envs),
                seed=args.seed, device="cpu", verbose=0)
    start = time.perf_counter()
    agent.learn(total_timesteps=args.steps)
    wall = time.perf_counter() - start
    env.close()
    partial = args.out / "ppo.partial.zip"
    agent.save(partial)
    os.replace(partial, args.out / "ppo.zip")
    run = {**{k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "trained_steps": agent.num_timesteps,
           "wall_seconds": round(wall, 1), "depthnav": depthnav.__version__, "gymnasium": gymnasium.__version__,
           "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}
    (args.out / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    print(f"trained {agent.num_timesteps} steps in {wall:.0f} s; agent written to {args.out / 'ppo.zip'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
