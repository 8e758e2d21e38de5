"""The local planners, a family of interchangeable parts: the :class:`~.base.Planner` protocol,
one module per family (:mod:`.exhaustive`, :mod:`.dwa`, :mod:`.learned`, :mod:`.mppi`) sharing
the sampling core (:mod:`.sampling`) and the named critics (:mod:`.critics`), and this registry,
which builds each planner from its own section of ``planner``.
"""

from __future__ import annotations

from typing import Any

from depthnav.config import GenerateConfig
from depthnav.config.planner import PlannerConfig
from depthnav.navigate.local.base import Plan, Planner, Target, wrap
from depthnav.navigate.local.dwa import DWAPlanner
from depthnav.navigate.local.exhaustive import ExhaustivePlanner
from depthnav.navigate.local.learned import LearnedGaussian, LearnedToGoal, NaivePlanner
from depthnav.navigate.local.mppi import MPPIPlanner

REGISTRY: dict[str, type] = {cls.name: cls for cls in (ExhaustivePlanner, DWAPlanner, MPPIPlanner, LearnedToGoal,
                                                        LearnedGaussian, NaivePlanner)}
"""Every planner by name."""
PLANNERS = tuple(REGISTRY)
NEEDS_HEAD = {"learned_to_goal": "collision_free", "learned_gaussian": "collision_free", "naive": "best_angle"}
"""The model head each learned planner loads."""


def make_planner(name: str, cfg: PlannerConfig, embodiment: GenerateConfig, knowledge: Any,
                 goal: tuple[float, float], model: Any = None, seed: int = 0, k: int | None = None) -> Planner:
    """The planner called ``name`` aiming at the episode's ``goal`` (x, y), metres: MPPI seeded by
    ``seed``; a learned planner on ``model`` with ``k`` candidates (default ``planner.learned.k``)."""
    cls = REGISTRY[name]
    if name == "mppi":
        return cls(cfg, embodiment, knowledge, goal, seed)
    if name in NEEDS_HEAD:
        return cls(cfg, embodiment, knowledge, goal, model, cfg.learned.k if k is None else k)
    return cls(cfg, embodiment, knowledge, goal)


__all__ = ["PLANNERS", "NEEDS_HEAD", "REGISTRY", "Plan", "Planner", "Target", "make_planner", "wrap"]
