"""The Gymnasium environments' own settings: the reward's weights, the action space, what the
planners' knowledge is and how a pixel without a return is written. Everything else (the world,
the robot, the camera, the noise, the planners' cadence) is navigate's: a navigate YAML
(``config=``), ``--set``-style ``overrides=[...]`` and the model file's embodiment (``model=``).

Every field can be given as a keyword of ``gymnasium.make`` (``reward={"success": 5.0}`` for a
weight, or a :class:`RewardConfig`); unknown keys are refused in one line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from depthnav.config import from_dict, to_dict
from depthnav.config.loader import non_negative
from depthnav.errors import ConfigError

ACTIONS = ("angle", "velocity")
NO_RETURNS = ("inf", "nan")


@dataclass
class RewardConfig:
    """The reward of one step: ``progress`` x (metres of path length to go reduced in the step)
    + ``success`` on SUCCEEDED - ``collision`` on COLLISION. Path length to go is measured along
    the global path the robot follows (the straight line to the goal in the forest), from the
    point of the path nearest the robot, plus the robot's distance from that point."""

    progress: float = 1.0
    """Reward per metre of path length to go reduced (negative when the robot loses ground)."""
    success: float = 10.0
    """Bonus on reaching the goal (SUCCEEDED)."""
    collision: float = 10.0
    """Penalty (subtracted) on touching an obstacle or a wall (COLLISION)."""

    def validate(self, prefix: str) -> None:
        for name in ("progress", "success", "collision"):
            non_negative(self, name, prefix)


@dataclass
class EnvConfig:
    """What a depthnav environment adds to navigate's settings."""

    action: Literal["angle", "velocity"] = "angle"
    """``angle``: Discrete(n_angles), a departure angle of the model's trajectory family from the
    current (v, w), followed until the next replanning; ``velocity``: a Box (v m/s, w rad/s)
    within the robot's limits, reached under its acceleration limits and held until then."""
    knowledge: Literal["perception", "costmap"] = "perception"
    """What the episode's checks use (navigate's knowledge): ``perception`` (PiPS on the newest
    image, the learned planner's) decides when a look shows the plan blocked (an early
    replanning); ``costmap`` replans every ``planner.cartesian_period``."""
    no_return: Literal["inf", "nan"] = "inf"
    """How a pixel without a return is written in ``depth``: ``inf`` (the default; the checkers
    of Gymnasium and Stable-Baselines3 pass) or ``nan`` (the renderer's own value: Gymnasium's
    check_env then fails, as its determinism checks compare observations with NaN != NaN)."""
    reward: RewardConfig = field(default_factory=RewardConfig)

    def validate(self) -> None:
        if self.action not in ACTIONS:
            raise ConfigError(f"action must be {' or '.join(ACTIONS)}; got {self.action!r}")
        if self.knowledge not in ("perception", "costmap"):
            raise ConfigError(f"knowledge must be perception or costmap; got {self.knowledge!r}")
        if self.no_return not in NO_RETURNS:
            raise ConfigError(f"no_return must be {' or '.join(NO_RETURNS)}; got {self.no_return!r}")
        self.reward.validate("reward.")


def env_config(action: str, knowledge: str, no_return: str, reward: RewardConfig | dict | None) -> EnvConfig:
    """The settings from ``gymnasium.make``'s keywords, converted by the fields' types and
    validated (one line naming the key on a bad one)."""
    weights = to_dict(reward) if isinstance(reward, RewardConfig) else dict(reward or {})
    if not isinstance(weights, dict):
        raise ConfigError(f"reward must be a dict of weights or a RewardConfig; got {reward!r}")
    cfg = from_dict(EnvConfig, {"action": action, "knowledge": knowledge, "no_return": no_return,
                                "reward": weights})
    cfg.validate()
    return cfg
