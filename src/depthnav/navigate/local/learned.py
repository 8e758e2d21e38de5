"""The learned planners: the collision-free model's confidences pick which departure angles to
check (``planner.learned``): ``learned_to_goal`` (the top k plus the angle nearest the goal),
``learned_gaussian`` (confidences times a Gaussian about the goal direction, top k), and
``naive`` (the best-angle model's winner, executed unchecked).

When every candidate of the first two is rejected, ``planner.learned.fallback`` says what next
(the paper's failure analysis): ``widen`` checks the next k most confident angles, then the next,
until every model angle was tried, then the exhaustive family; ``exhaustive`` goes there at once.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from depthnav.config import GenerateConfig
from depthnav.config.planner import PlannerConfig
from depthnav.goal import gaussian_goal_bias, most_confident, to_goal_angles
from depthnav.navigate.local.sampling import SamplingPlanner
from depthnav.trajectory import angle_grid


class LearnedPlanner(SamplingPlanner):
    """A planner whose first stage is the angles the model ranks best; ``k`` of them."""

    fallback_allowed = True

    def __init__(self, cfg: PlannerConfig, embodiment: GenerateConfig, knowledge: Any,
                 goal: tuple[float, float], model: Any, k: int) -> None:
        super().__init__(cfg, embodiment, knowledge, goal)
        self.model, self.k = model, k

    def rank(self, confidence: np.ndarray, local_goal: tuple[float, float]) -> tuple[list[int], np.ndarray]:
        """(the angle indices to check first, every angle index best first) from the model's
        output (n_angles,) and the target in the robot frame (x, y), metres."""
        raise NotImplementedError

    def stages(self, depth: np.ndarray, pose: tuple[float, float, float],
               timings: dict[str, float]) -> list[np.ndarray | None]:
        t0 = time.perf_counter()
        out = np.asarray(self.model.run(depth[None])[0])
        timings["inference"] += time.perf_counter() - t0
        self.last_confidence = out
        angles = self.model.angles
        gx, gy = self.goal[0] - pose[0], self.goal[1] - pose[1]
        local_goal = (math.cos(pose[2]) * gx + math.sin(pose[2]) * gy, -math.sin(pose[2]) * gx + math.cos(pose[2]) * gy)
        chosen, ranking = self.rank(out, local_goal)
        first = angles[np.asarray(chosen, dtype=int)]
        stages: list[np.ndarray | None] = [first]
        fallback = self.cfg.learned.fallback
        if not self.fallback_allowed or fallback == "none":
            return stages
        if fallback == "widen":
            tried = {round(float(a), 12) for a in first}
            rest = [a for a in angles[ranking] if round(float(a), 12) not in tried]
            stages += [np.asarray(rest[i:i + self.k]) for i in range(0, len(rest), self.k)]
        stages.append(angle_grid(self.max_angle, self.cfg.exhaustive.angles))
        return stages


class LearnedToGoal(LearnedPlanner):
    name = "learned_to_goal"

    def rank(self, confidence: np.ndarray, local_goal: tuple[float, float]) -> tuple[list[int], np.ndarray]:
        chosen = to_goal_angles(confidence, self.model.angles, local_goal, self.k)
        return chosen, np.asarray(most_confident(confidence, len(self.model.angles)))


class LearnedGaussian(LearnedPlanner):
    name = "learned_gaussian"

    def rank(self, confidence: np.ndarray, local_goal: tuple[float, float]) -> tuple[list[int], np.ndarray]:
        biased = gaussian_goal_bias(confidence, self.model.angles, local_goal, self.cfg.learned.sigma)
        return most_confident(biased, self.k), np.asarray(most_confident(biased, len(self.model.angles)))


class NaivePlanner(LearnedPlanner):
    """The best-angle model's winner, executed without a check (and so without a fallback)."""

    name = "naive"
    checks = False
    fallback_allowed = False

    def rank(self, confidence: np.ndarray, local_goal: tuple[float, float]) -> tuple[list[int], np.ndarray]:
        best = int(np.argmax(confidence))
        return [best], np.asarray([best])
