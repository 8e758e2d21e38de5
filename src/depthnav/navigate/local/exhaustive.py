"""The exhaustive planner: ``planner.exhaustive.angles`` departure angles across the model's
range, every one checked (the paper's baseline)."""

from __future__ import annotations

import numpy as np

from depthnav.navigate.local.sampling import SamplingPlanner
from depthnav.trajectory import angle_grid


class ExhaustivePlanner(SamplingPlanner):
    name = "exhaustive"

    def stages(self, depth: np.ndarray, pose: tuple[float, float, float],
               timings: dict[str, float]) -> list[np.ndarray | None]:
        return [angle_grid(self.max_angle, self.cfg.exhaustive.angles)]
