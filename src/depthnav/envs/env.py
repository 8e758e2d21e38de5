"""The Gymnasium environment of every depthnav world: one step is one of navigate's replannings.

``reset`` starts a world episode (:mod:`.episodes`) on navigate's own episode loop
(:mod:`.loop`) and returns the first replanning's observation (:mod:`.observations`); ``step``
hands the loop the plan of an action (:mod:`.actions`) and returns when it next replans or the
episode ends. ``terminated`` on SUCCEEDED or COLLISION, ``truncated`` on STUCK or TIMED_OUT
(``timeout`` simulated seconds); the reward is :mod:`.reward`'s.

``info`` at every step: ``outcome`` (None until the end, then navigate's), ``time`` (simulated
seconds), ``replannings`` and ``trajectories_checked`` so far and ``checks`` (this step's; a
planner's checks count, an action's are none), ``to_go`` (metres of path still to go), ``pose``
(world x, y, heading), ``barrels`` and ``scene`` (the episode, as navigate names it), and the
expert's labels of the state (:mod:`.expert`): ``expert_distance`` (n_angles,) metres and
``expert_free`` (n_angles,) bool; at the end also ``path_length`` (metres driven).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import gymnasium
import numpy as np

from depthnav.envs.actions import ActionPlans, action_space
from depthnav.envs.config import RewardConfig
from depthnav.envs.episodes import Episode, EpisodeParts, chosen_episode, draw_episode, episode_generator
from depthnav.envs.expert import Expert
from depthnav.envs.loop import EpisodeThread, Finish, Request
from depthnav.envs.observations import observation, observation_space
from depthnav.envs.reward import length_to_go, step_reward
from depthnav.envs.settings import EnvSettings, describe, resolve
from depthnav.errors import DepthnavError
from depthnav.navigate.local import Plan

TERMINAL = ("SUCCEEDED", "COLLISION")
"""Outcomes that terminate an episode (the others truncate it)."""
SEED_DRAW = 2 ** 63
"""Reset seeds drawn when none was ever given."""


class DepthnavEnv(gymnasium.Env):
    """A depthnav world as a Gymnasium environment (``gymnasium.make("depthnav/Forest-v0")``).

    Args:
        world: forest, sector_sparse, sector_dense or a YAML world file.
        model: a model file whose embodiment (robot, camera, trajectory family, labels) is used.
        config: a navigate YAML (default: navigate's defaults).
        overrides: ``key=value`` strings, as navigate's ``--set``.
        barrels: the forest's barrel counts (a count or a list).
        knowledge, sensor_noise, renderer: as navigate's options.
        action: ``angle`` (Discrete) or ``velocity`` (a (v, w) Box).
        reward: weights (:class:`~depthnav.envs.config.RewardConfig` or a dict of them).
        no_return: ``inf`` or ``nan``, how a pixel without a return is written.
        expert: compute the expert's labels for ``info`` (False: leave them out).
        force: allow embodiment overrides of a model's settings (navigate's ``--force``).
    """

    metadata = {"render_modes": []}

    def __init__(self, world: str = "forest", model: str | Path | None = None, config: str | Path | None = None,
                 overrides: Sequence[str] = (), barrels: int | Sequence[int] | None = None,
                 knowledge: str = "perception", sensor_noise: str | None = None, renderer: str | None = None,
                 action: str = "angle", reward: RewardConfig | dict | None = None, no_return: str = "inf",
                 expert: bool = True, force: bool = False) -> None:
        self.settings: EnvSettings = resolve(world, model, config, overrides, barrels, knowledge, sensor_noise,
                                             renderer, action, reward, no_return, force)
        self.observation_space = observation_space(self.settings)
        self.action_space = action_space(self.settings)
        self._plans = ActionPlans(self.settings, self.action_space)
        self._expert = Expert(self.settings) if expert else None
        self._thread: EpisodeThread | None = None
        self._draws: np.random.Generator | None = None
        self._episode: Episode | None = None
        self._request: Request | None = None
        self._to_go = 0.0
        self._counts = {"replannings": 0, "trajectories_checked": 0}

    def __repr__(self) -> str:
        return f"DepthnavEnv({', '.join(f'{k}={v!r}' for k, v in describe(self.settings).items() if v is not None)})"

    # -- what a policy of depthnav's planners reads ----------------------------------------
    @property
    def decision(self) -> Request | None:
        """The replanning waiting for a decision (None before a reset and after the end)."""
        return self._request

    @property
    def episode_parts(self) -> EpisodeParts | None:
        """The running episode's world, knowledge and route."""
        return self._thread.parts if self._thread is not None else None

    # -- the Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: navigate's episode ``options`` names, else the next one drawn from the
        ``envs/episode`` stream (reseeded by ``seed``)."""
        super().reset(seed=seed)
        if seed is not None or self._draws is None:
            key = seed if seed is not None else int(self.np_random.integers(SEED_DRAW))
            self._draws = episode_generator(self.settings, key)
        episode = chosen_episode(self.settings, options) if options else draw_episode(self.settings, self._draws)
        if self._thread is None:
            self._thread = EpisodeThread(self.settings)
        self._episode, self._counts = episode, {"replannings": 0, "trajectories_checked": 0}
        self._request = None
        first = self._thread.start(episode)
        assert isinstance(first, Request), "every episode starts with a replanning"
        self._request = first
        self._to_go = self._length_to_go(first.pose)
        return self._observation(first), self._info(first, 0)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Follow the plan of ``action`` until the next replanning or the end."""
        request = self._waiting()
        return self.step_plan(self._plans.plan(action, request))

    def step_plan(self, plan: Plan | None, checked: int = 0, timings: dict[str, float] | None = None
                  ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """:meth:`step` with the decision given as a depthnav planner's plan (None: no candidate
        survived), ``checked`` the trajectories its planner checked: what
        :class:`~depthnav.envs.policy.PlannerPolicy` drives with."""
        self._waiting()
        assert self._thread is not None
        self._counts["replannings"] += 1
        self._counts["trajectories_checked"] += int(checked)
        try:
            reply = self._thread.decide(plan, int(checked), timings)
        except BaseException:  # the loop failed: that episode is over
            self._request = None
            raise
        outcome = reply.result.outcome if isinstance(reply, Finish) else None
        pose = reply.pose
        to_go = self._length_to_go(pose)
        reward = step_reward(self.settings.env.reward, self._to_go - to_go, outcome)
        self._to_go = to_go
        self._request = reply if isinstance(reply, Request) else None
        info = self._info(reply, int(checked))
        return self._observation(reply), reward, outcome in TERMINAL, outcome not in (None, *TERMINAL), info

    def close(self) -> None:
        if self._thread is not None:
            self._thread.close()
            self._thread = None
        self._request = None
        super().close()

    # -- parts -------------------------------------------------------------------------------
    def _waiting(self) -> Request:
        if self._request is None:
            raise DepthnavError("no episode is running: call reset() first (and again after terminated or truncated)")
        return self._request

    def _length_to_go(self, pose: tuple[float, float, float]) -> float:
        parts = self.episode_parts
        assert parts is not None
        return length_to_go(parts.route.path, np.asarray(pose[:2]))

    def _observation(self, state: Request | Finish) -> dict[str, np.ndarray]:
        target = state.target[0] if isinstance(state, Request) else state.target
        return observation(state.depth, state.pose, state.v, state.w, target, self.settings.env.no_return)

    def _info(self, state: Request | Finish, checked: int) -> dict[str, Any]:
        assert self._episode is not None
        parts = self.episode_parts
        assert parts is not None
        done = isinstance(state, Finish)
        info: dict[str, Any] = {
            "outcome": state.result.outcome if done else None,
            "time": float(state.result.time if done else state.time),
            "replannings": self._counts["replannings"], "checks": checked,
            "trajectories_checked": self._counts["trajectories_checked"], "to_go": self._to_go,
            "pose": np.array(state.pose, dtype=np.float64), "barrels": self._episode.barrels,
            "scene": self._episode.scene}
        if self._expert is not None:
            info["expert_distance"], info["expert_free"] = self._expert.labels(parts.world.solids, state.pose, state.v,
                                                                               state.w)
        if done:
            info["path_length"] = float(state.result.path_length)
        return info
