"""What one drive of an episode is built from, as `depthnav navigate` builds it: the renderer of
the episode's world (kept while the world stays the same) with the sensor noise, the planner's
knowledge and the route. :class:`~depthnav.navigate.runner.EpisodeRunner` and the Gymnasium
environments (:mod:`depthnav.envs.episodes`) both build their drives here, so an environment's
episode is navigate's by construction."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from depthnav import objects
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.config.noise import resolve_noise
from depthnav.navigate.geometry import World
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.routing.route import Route
from depthnav.navigate.routing.seen import SeenMap
from depthnav.navigate.specs import EpisodeSpec
from depthnav.noise import NoisyRenderer, SensorNoise
from depthnav.scene import world_mjcf
from depthnav.sensor import make_renderer


def scene_mjcf(scene: World, embodiment: GenerateConfig) -> str:
    """The MJCF of an episode's world with the robot and its camera (openable in MuJoCo's viewer)."""
    return world_mjcf(objects.mjcf_geoms(scene.solids), embodiment.robot, embodiment.camera, f"depthnav_{scene.name}")


class SceneRenderers:
    """The renderer of the last world drawn, made again only when the world changes (one per
    thread: an OpenGL renderer belongs to the thread that made it), and the run's sensor noise."""

    def __init__(self, cfg: NavigateConfig, embodiment: GenerateConfig) -> None:
        self.cfg, self.embodiment = cfg, embodiment
        noise = resolve_noise(cfg.sensor_noise, "sensor_noise")
        self.noise = SensorNoise(noise, embodiment.camera, "navigate/noise", cfg.seed) if noise.active else None
        self._mjcf: str | None = None
        self._renderer: Any = None

    def renderer(self, scene: World) -> Any:
        """A renderer of ``scene``'s model (reused while the world stays the same)."""
        mjcf = scene_mjcf(scene, self.embodiment)
        if mjcf != self._mjcf:
            self.close()
            self._renderer = make_renderer(self.cfg.renderer, self.embodiment.robot, self.embodiment.camera, 0, mjcf,
                                           solids=scene.solids)  # what the analytic renderer draws
            self._mjcf = mjcf
        return self._renderer

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self._renderer, self._mjcf = None, None


@dataclass
class DriveParts:
    """One drive's parts."""

    knowledge: Any
    route: Route
    renderer: Any
    """The world's renderer, wrapped in the sensor noise when there is one."""
    key: tuple[int, int]
    """The episode's stream key (a replayed world keeps its own)."""
    routing_seconds: float
    """Wall seconds the route's first global plan took (timed as global planning)."""


def drive_parts(cfg: NavigateConfig, embodiment: GenerateConfig, scene: World, spec: EpisodeSpec,
                renderers: SceneRenderers, route_class: type[Route] = Route) -> DriveParts:
    """The knowledge, the route (a ``route_class``) and the renderer of one drive of ``spec``
    through ``scene``, fresh but for the renderer."""
    kind = "perception" if spec.knowledge == "none" else spec.knowledge
    memory = cfg.planner.egocylindrical if cfg.planner.memory == "egocylindrical" else None
    knowledge = make_knowledge(kind, embodiment, scene.bounds, cfg.planner.costmap, memory)
    key = scene.key or (spec.barrels, spec.scene)
    t0 = time.perf_counter()
    seen = SeenMap(scene, embodiment.robot, embodiment.camera, cfg.planner.costmap,
                   cfg.planner.route.resolution) if cfg.planner.global_map == "seen" else None
    route = route_class(scene, embodiment.robot, cfg.planner.route, seen)
    routing = time.perf_counter() - t0
    renderer = renderers.renderer(scene)
    if renderers.noise is not None:  # the same scene gives every planner the same noise stream
        renderer = NoisyRenderer(renderer, renderers.noise, *key)
    return DriveParts(knowledge, route, renderer, (int(key[0]), int(key[1])), routing)
