"""The dynamic window approach: ``planner.dwa.speeds`` x ``planner.dwa.turn_rates`` constant
(v, w) arcs of ``planner.dwa.horizon`` seconds inside the window the robot's accelerations reach
in ``planner.dwa.window`` seconds, checked and scored like every sampling planner."""

from __future__ import annotations

import numpy as np

from depthnav.navigate.geometry import to_world
from depthnav.navigate.local.sampling import SamplingPlanner


class DWAPlanner(SamplingPlanner):
    name = "dwa"

    def stages(self, depth: np.ndarray, pose: tuple[float, float, float],
               timings: dict[str, float]) -> list[np.ndarray | None]:
        return [None]

    def candidates(self, angles: np.ndarray | None, pose: tuple[float, float, float], v: float,
                   w: float) -> tuple[np.ndarray, np.ndarray]:
        """((C, P, 3) world poses, (C, P, 2) (v, w)) of the window's arcs (exact circles)."""
        r, d = self.robot, self.cfg.dwa
        vs = np.linspace(max(0.05, v - r.max_accel * d.window), min(r.max_speed, v + r.max_accel * d.window),
                         d.speeds)
        ws = np.linspace(max(-r.max_turn_rate, w - r.max_turn_accel * d.window),
                         min(r.max_turn_rate, w + r.max_turn_accel * d.window), d.turn_rates)
        vv, ww = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        t = np.arange(int(round(d.horizon / self.pose_dt)) + 1) * self.pose_dt
        th = ww[:, None] * t[None, :]
        safe_w = np.where(np.abs(ww) < 1e-9, 1.0, ww)[:, None]
        x = np.where(np.abs(ww[:, None]) < 1e-9, vv[:, None] * t, vv[:, None] * np.sin(th) / safe_w)
        y = np.where(np.abs(ww[:, None]) < 1e-9, 0.0, vv[:, None] * (1 - np.cos(th)) / safe_w)
        local = np.stack([x, y, th], axis=-1)
        vel = np.stack([np.broadcast_to(vv[:, None], x.shape), np.broadcast_to(ww[:, None], x.shape)], axis=-1)
        return to_world(local, pose), vel
