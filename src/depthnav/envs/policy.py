"""depthnav's planners as policies on the environments: :class:`PlannerPolicy` plans each of the
environment's replannings with a real planner (exhaustive, DWA, MPPI, the learned ones), built
for each episode exactly as `depthnav navigate` builds it (the episode's knowledge, goal, target,
the planner stream's seed, the model), and hands its plan to ``step_plan``. The environment's
loop is navigate's, so the episodes it drives are navigate's: outcome, time, path and checks.

```python
env = gymnasium.make("depthnav/Forest-v0", model="data/models/cans.onnx")
policy = PlannerPolicy(env, "learned_to_goal", model="data/models/cans.onnx")
info = policy.run_episode(seed=3)          # or, step by step: obs, reward, term, trunc, info = policy.step()
```
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium

from depthnav import rng as streams
from depthnav.config import embodiment_differences
from depthnav.deploy.modelfile import LoadedModel, load_model
from depthnav.envs.env import DepthnavEnv
from depthnav.envs.episodes import EpisodeParts
from depthnav.errors import DepthnavError
from depthnav.navigate.local import NEEDS_HEAD, PLANNERS, Plan, Planner, make_planner


class PlannerPolicy:
    """Planner ``planner`` of :data:`depthnav.navigate.local.PLANNERS` driving ``env`` (a
    depthnav environment, wrapped or not); the learned ones run ``model`` (a model file with the
    planner's head, trained for the environment's embodiment, or one already loaded); ``k``
    candidates (default ``planner.learned.k``)."""

    def __init__(self, env: gymnasium.Env, planner: str, model: str | Path | LoadedModel | None = None,
                 k: int | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, DepthnavEnv):
            raise DepthnavError(f"PlannerPolicy drives depthnav environments; got {type(base).__name__}")
        if planner not in PLANNERS:
            raise DepthnavError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
        self.env, self.base, self.name, self.k = env, base, planner, k
        settings = base.settings
        self.model: LoadedModel | None = None
        head = NEEDS_HEAD.get(planner)
        if head is not None:
            if model is None:
                raise DepthnavError(f"planner {planner} needs a {head} model: pass model=FILE (a `depthnav export` file)")
            self.model = model if isinstance(model, LoadedModel) else load_model(Path(model), settings.nav.threads)
            if self.model.head != head:
                raise DepthnavError(f"planner {planner} needs a {head} model; {self.model.path} has head "
                                    f"{self.model.head}")
            differ = embodiment_differences(settings.embodiment, self.model.embodiment)
            if differ:
                raise DepthnavError(f"{self.model.path} was trained for another embodiment than the environment's "
                                    f"({'; '.join(differ[:3])}); make the environment with model={self.model.path}")
        self._parts: EpisodeParts | None = None
        self.planner: Planner | None = None

    def _planner(self, parts: EpisodeParts) -> Planner:
        """The episode's planner, built once per episode as navigate's runner builds it."""
        if parts is not self._parts or self.planner is None:
            settings = self.base.settings
            seed = streams.integer_seed("navigate/planner", settings.nav.seed, *parts.key)
            self.planner = make_planner(self.name, settings.nav.planner, settings.embodiment, parts.knowledge,
                                        parts.world.goal, self.model, seed, self.k)
            self._parts = parts
        return self.planner

    def plan(self) -> tuple[Plan | None, int, dict[str, float]]:
        """(the planner's plan of the waiting replanning, the trajectories it checked, its timings)."""
        request, parts = self.base.decision, self.base.episode_parts
        if request is None or parts is None:
            raise DepthnavError("no episode is running: call env.reset() first (and again after it ended)")
        planner = self._planner(parts)
        planner.stop_at_target, planner.goal_tolerance = request.stop_at_target, request.goal_tolerance
        planner.set_target(*request.target)
        plan = planner.plan(request.depth, request.pose, request.v, request.w)
        return plan, planner.last_checked, dict(planner.last_timings)

    def step(self) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One step of the environment with the planner's decision."""
        return self.base.step_plan(*self.plan())

    def run_episode(self, seed: int | None = None, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """Reset (``seed``, ``options`` as for ``env.reset``) and drive to the end; the last info."""
        _, info = self.env.reset(seed=seed, options=options)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = self.step()
        return info
