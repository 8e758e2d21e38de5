"""navigate's own episode loop (:func:`depthnav.navigate.episode.run_episode`), unchanged, on a
worker thread, with a proxy in the planner's place: at every replanning the loop calls the
proxy's ``plan(depth, pose, v, w)``, the proxy hands that request out to the environment's
``step`` and waits for its decision (a :class:`~depthnav.navigate.local.Plan`), and ``step``
returns when the loop next asks or the episode ends. The two threads take turns (blocking
queues): exactly one of them runs at any time, so an episode is as deterministic as navigate's,
and a planner that plans on the requests (:class:`~depthnav.envs.policy.PlannerPolicy`) drives
navigate's episode exactly.

The thread lives as long as the environment (one per environment, and so one per subprocess of
an ``AsyncVectorEnv``); everything it simulates, rendering included, runs on it. An exception in
the loop is raised again by the ``step`` or ``reset`` that waits on it; ``close`` ends the thread.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from depthnav.envs.episodes import Episode, EpisodeParts, PartsMaker
from depthnav.envs.settings import EnvSettings
from depthnav.navigate.episode import EpisodeResult, run_episode
from depthnav.navigate.local import Plan
from depthnav.navigate.routing.route import Route

REPLY_POLL_S = 1.0
"""How often a wait on the loop checks that its thread is still alive, seconds."""


@dataclass
class Request:
    """One replanning's question: what navigate's planner would be given."""

    depth: np.ndarray
    """(H, W) float32 metres, NaN without a return: the image the planner gets (and its knowledge holds)."""
    pose: tuple[float, float, float]
    """World pose (x, y metres, heading radians)."""
    v: float
    """Speed the plan starts from, m/s."""
    w: float
    """Turn rate the plan starts from, rad/s."""
    target: tuple[np.ndarray, np.ndarray, np.ndarray]
    """The planner's ``set_target`` arguments: (target (2,), path segment origin (2,), direction (2,))."""
    stop_at_target: bool
    """The episode's setting of the planner's ``stop_at_target`` (a carrot on a global path)."""
    goal_tolerance: float
    """The episode's setting of the planner's ``goal_tolerance`` (goal approach), metres."""
    time: float
    """Simulated seconds at the image."""


@dataclass
class Finish:
    """An episode's end: navigate's result and the state it ended in."""

    result: EpisodeResult
    depth: np.ndarray
    """(H, W) the image at the final pose."""
    pose: tuple[float, float, float]
    v: float
    w: float
    target: np.ndarray
    """(2,) what the planner would aim at from there."""


class TimedRoute(Route):
    """navigate's route, remembering the simulated time of the last image it was shown (the
    episode loop shows it every image, with the time)."""

    last_look = 0.0

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float) -> None:
        self.last_look = t
        super().observe(depth, pose, t)


class _Stopped(Exception):
    """The environment abandoned the episode (a reset before its end, or close)."""

    def __init__(self, closing: bool) -> None:
        super().__init__("episode abandoned")
        self.closing = closing


class ProxyPlanner:
    """The planner the loop drives: the episode's knowledge, and every plan asked of the environment."""

    name = "env"

    def __init__(self, knowledge: Any, route: TimedRoute, goal: tuple[float, float], ask: Any) -> None:
        self.knowledge, self.route, self.ask = knowledge, route, ask
        self.goal_tolerance = 0.0
        self.stop_at_target = False
        self.last_checked = 0
        self.last_timings: dict[str, float] = {}
        self.last_plan: Plan | None = None
        goal_xy = np.asarray(goal, dtype=float)
        self.target = (goal_xy, np.zeros(2), goal_xy)

    def set_target(self, target: np.ndarray, path_origin: np.ndarray, path_direction: np.ndarray) -> None:
        self.target = tuple(np.array(a, dtype=float) for a in (target, path_origin, path_direction))

    def plan(self, depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float) -> Plan | None:
        request = Request(depth, tuple(float(p) for p in pose), float(v), float(w), self.target,  # type: ignore[arg-type]
                          self.stop_at_target, self.goal_tolerance, float(self.route.last_look))
        plan, checked, timings = self.ask(request)
        if plan is not None:  # the loop records every plan's candidates (pictures only): keep none
            plan = Plan(plan.poses, plan.velocities, plan.candidates[:0], plan.checked)
        self.last_checked, self.last_timings, self.last_plan = checked, timings, plan
        return plan


def final_velocity(plan: Plan | None, pose: np.ndarray) -> tuple[float, float]:
    """(v, w) at the episode's last pose: the last plan's at the pose equal to it (the loop copies
    each pose out of the plan), (0, 0) when the robot ended standing (after a turn or a back-up)."""
    if plan is None:
        return 0.0, 0.0
    at = np.flatnonzero((plan.poses == np.asarray(pose)).all(axis=1))
    return (0.0, 0.0) if len(at) == 0 else tuple(float(x) for x in plan.velocities[at[-1]])  # type: ignore[return-value]


class EpisodeThread:
    """The worker thread and its two queues (loop -> environment, environment -> loop)."""

    def __init__(self, settings: EnvSettings) -> None:
        self.settings = settings
        self.parts: EpisodeParts | None = None
        """The running (or last) episode's parts, set before its first request."""
        self.waiting = False
        """Whether the loop is waiting for a decision."""
        self._out: queue.Queue = queue.Queue()
        self._in: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._serve, name="depthnav-episode", daemon=True)
        self._thread.start()

    # -- the environment's side -------------------------------------------------------------
    def start(self, episode: Episode) -> Request | Finish:
        """Abandon any running episode, start ``episode``; its first request (or its end)."""
        self.abandon()
        self._in.put(("episode", episode))
        return self._reply()

    def decide(self, plan: Plan | None, checked: int = 0, timings: dict[str, float] | None = None) -> Request | Finish:
        """Hand the loop its decision; the next request, or the episode's end."""
        assert self.waiting, "no request is waiting for a decision"
        self._in.put(("plan", (plan, checked, dict(timings or {}))))
        return self._reply()

    def abandon(self) -> None:
        """Stop a running episode where it is (nothing of it is kept)."""
        if self.waiting:
            self._in.put(("abandon", None))
            self._reply()

    def close(self) -> None:
        """End the thread (a running episode is abandoned first)."""
        if self._thread.is_alive():
            self.abandon()
            self._in.put(("stop", None))
            self._thread.join(timeout=30)

    def _reply(self) -> Any:
        while True:
            try:
                kind, payload = self._out.get(timeout=REPLY_POLL_S)
                break
            except queue.Empty:
                if not self._thread.is_alive():
                    raise RuntimeError("depthnav's episode thread ended unexpectedly; create the environment again") \
                        from None
        self.waiting = kind == "plan"
        if kind == "error":
            raise payload
        return payload

    # -- the loop's side --------------------------------------------------------------------
    def _ask(self, request: Request) -> tuple[Plan | None, int, dict[str, float]]:
        self._out.put(("plan", request))
        kind, payload = self._in.get()
        if kind == "plan":
            return payload
        assert kind in ("abandon", "stop"), kind
        raise _Stopped(kind == "stop")

    def _serve(self) -> None:
        maker = PartsMaker(self.settings)
        try:
            while True:
                kind, payload = self._in.get()
                if kind == "stop":
                    return
                if kind != "episode":
                    continue
                try:
                    self._out.put(("done", self._drive(maker, payload)))
                except _Stopped as stopped:
                    self._out.put(("abandoned", None))
                    if stopped.closing:
                        return
                except BaseException as exc:  # raised again in the thread that waits on it
                    self._out.put(("error", exc))
        finally:
            maker.close()

    def _drive(self, maker: PartsMaker, episode: Episode) -> Finish:
        nav, embodiment = self.settings.nav, self.settings.embodiment
        parts = maker.parts(episode, TimedRoute)
        proxy = ProxyPlanner(parts.knowledge, parts.route, parts.world.goal, self._ask)
        self.parts = parts
        # record=True for the final pose (the path); the proxy's plans carry no candidates to record
        result = run_episode(nav, embodiment, proxy, parts.renderer, parts.world, parts.route, record=True)
        assert result.path is not None
        pose = result.path[-1].copy()
        depth = parts.renderer.render(None, tuple(pose))
        v, w = final_velocity(proxy.last_plan, pose)
        target = np.array(parts.route.target(pose[:2])[0], dtype=float)
        return Finish(result, depth, (float(pose[0]), float(pose[1]), float(pose[2])), v, w, target)
