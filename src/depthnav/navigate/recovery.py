"""Recovery behaviours (``planner.recovery``): what the robot does when its local planner finds
no candidate, or when it has not moved for ``stuck_time``, before the episode is given up.

- ``nav2``: Nav2's default behaviour tree, one behaviour per failure in its round robin: clear
  the maps (the local knowledge and the seen global map), spin (looking as it turns), wait,
  back up (stopping short of a cell the global map shows occupied); ``planner.nav2``.
- ``visual``: depthnav's own, for a narrow-field depth camera: a scan (turn through a full
  circle in steps, looking at each heading: every look feeds the maps and the memory; score
  the free depth seen there, face the freest heading that the global map leaves open), then,
  if the local planner still finds nothing, a back-up; ``planner.visual``.

After every behaviour the global path is planned again and the local planner plans from the new
state; a behaviour that leaves it without a plan hands over to the next. After ``retries``
behaviours the episode ends STUCK. Each behaviour's count and simulated seconds are recorded.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from depthnav.camera import pixel_rays
from depthnav.config import CameraConfig, RobotConfig
from depthnav.config.planner import PlannerConfig
from depthnav.navigate.grid import segments_free
from depthnav.navigate.local.base import wrap

RECOVERY_BEHAVIOURS = ("clear", "spin", "wait", "backup", "scan")
"""Every behaviour, in the CSV's column order."""
SEQUENCES = {"nav2": ("clear", "spin", "wait", "backup"), "visual": ("scan", "backup")}
"""Each recovery mode's behaviours, in the order they take turns."""
LOOK_STEP = 0.8
"""A spin looks at least every this many radians (under the camera's field of view)."""


class Drive(Protocol):
    """What a behaviour moves and reads (the episode's state, :class:`depthnav.navigate.episode._Drive`)."""

    pose: np.ndarray
    """(3,) x, y metres, heading radians, world frame."""
    t: float
    """Simulated seconds."""
    depth: np.ndarray
    """(H, W) the newest depth image, metres."""
    camera: CameraConfig
    robot: RobotConfig
    planner: Any
    route: Any

    def look(self) -> np.ndarray: ...

    def turn(self, angle: float, look_every: float = 0.0) -> None: ...

    def back_up(self, distance: float, speed: float) -> str | None: ...


class Recoveries:
    """The behaviours of one episode in turn, their counts and their simulated seconds."""

    def __init__(self, kind: str, cfg: PlannerConfig) -> None:
        """``kind``: nav2 or visual; ``cfg``: the planner section (``nav2``, ``visual``)."""
        self.kind, self.cfg = kind, cfg
        self.sequence = SEQUENCES[kind]
        self.retries = cfg.nav2.retries if kind == "nav2" else cfg.visual.retries
        self.used = 0
        self.counts = dict.fromkeys(RECOVERY_BEHAVIOURS, 0)
        self.seconds = dict.fromkeys(RECOVERY_BEHAVIOURS, 0.0)

    @property
    def exhausted(self) -> bool:
        return self.used >= self.retries

    def run_next(self, drive: Drive) -> str | None:
        """Run the next behaviour on ``drive``; the outcome it ended the episode with
        (COLLISION while backing up), else None."""
        name = self.sequence[self.used % len(self.sequence)]
        self.used += 1
        t0 = drive.t
        outcome = getattr(self, f"_{name}")(drive)
        self.counts[name] += 1
        self.seconds[name] += drive.t - t0
        return outcome

    # -- the behaviours ---------------------------------------------------------------------
    def _clear(self, drive: Drive) -> None:
        for target in (drive.planner.knowledge, drive.route.seen):
            if target is not None and hasattr(target, "clear"):
                target.clear()
        drive.look()

    def _spin(self, drive: Drive) -> None:
        drive.turn(self.cfg.nav2.spin_dist, look_every=LOOK_STEP)

    def _wait(self, drive: Drive) -> None:
        drive.t += self.cfg.nav2.wait_duration
        drive.look()

    def _backup(self, drive: Drive) -> str | None:
        settings = self.cfg.nav2 if self.kind == "nav2" else self.cfg.visual
        return drive.back_up(settings.backup_dist, settings.backup_speed)

    def _scan(self, drive: Drive) -> None:
        """Turn through a full circle in equal steps of at most ``visual.step``, look at each
        heading, then face the best: the most free depth ahead, ties towards the global path,
        among the headings whose first metre the global map leaves free (any, if none is)."""
        visual = self.cfg.visual
        n = max(2, math.ceil(2 * math.pi / visual.step - 1e-9))
        step = 2 * math.pi / n
        target = drive.route.target(drive.pose[:2])[0]
        bearing = math.atan2(target[1] - drive.pose[1], target[0] - drive.pose[0])
        grid, rays = drive.route.grid, pixel_rays(drive.camera)
        best: tuple[float, float] | None = None
        for k in range(n):
            if k:
                drive.turn(step)
            depth = drive.look() if k else drive.depth
            heading = float(drive.pose[2])
            score = free_depth(depth, rays, drive, visual.free_range) + visual.path_weight * math.cos(heading - bearing)
            ahead = drive.pose[:2] + np.array([math.cos(heading), math.sin(heading)])
            if grid is not None and not segments_free(grid, drive.pose[:2], ahead[None])[0]:
                score -= 1e3  # the map says a wall or a seen obstacle is right there
            if best is None or score > best[0]:
                best = (score, heading)
        assert best is not None
        drive.turn(float(wrap(best[1] - float(drive.pose[2]))))
        drive.look()


def free_depth(depth: np.ndarray, rays: np.ndarray, drive: Drive, free_range: float) -> float:
    """Mean over the middle half of the image's columns of the z-depth (forward distance) to the
    nearest return inside the robot's height band, at most ``free_range`` metres (a column with
    none counts as free to ``free_range``); ``rays`` (H, W, 3) are the camera's pixel rays."""
    camera, robot = drive.camera, drive.robot
    with np.errstate(invalid="ignore"):
        z = camera.mount_z + depth * rays[..., 2]
        obstacle = np.isfinite(depth) & (z >= robot.floor_tolerance) & (z <= robot.height)
    ahead = np.where(obstacle, depth, np.inf).min(axis=0)
    w = depth.shape[1]
    return float(np.minimum(ahead[w // 4: w - w // 4], free_range).mean())
