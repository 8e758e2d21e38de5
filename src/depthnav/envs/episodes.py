"""Which world episode a reset drives, and the parts it is driven with, built by the code that
builds navigate's (:func:`depthnav.navigate.drive_parts.drive_parts`): the episode's world, the
knowledge, the route (and the seen map), the renderer with the sensor noise.

An episode is ``(barrels, scene)``: in the forest the barrel count and the scene index of the run
seed (``nav.seed``), elsewhere ``barrels = 0`` and the start/goal pair (a sector world) or the
file's episode. ``reset(seed=S)`` draws it from the ``envs/episode`` stream at S (entropy: the run
seed), and every later reset without a seed draws the next one from the same generator; a
``reset(options={"barrels": b, "scene": s})`` drives that episode, navigate's episode of that
barrel count and scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from depthnav import rng as streams
from depthnav.envs.settings import EnvSettings
from depthnav.errors import DepthnavError
from depthnav.navigate.drive_parts import SceneRenderers, drive_parts
from depthnav.navigate.geometry import World
from depthnav.navigate.routing.route import Route
from depthnav.navigate.specs import EpisodeSpec, spec_world

SCENES = 2 ** 31
"""Forest scenes and sector pairs a seeded reset draws from (each index is another world)."""
OPTIONS = ("barrels", "scene")


@dataclass(frozen=True)
class Episode:
    barrels: int
    """The forest's barrel count (0 in other worlds)."""
    scene: int
    """The forest's scene index, the sector world's start/goal pair or the world file's episode."""

    def spec(self, settings: EnvSettings, planner: str = "") -> EpisodeSpec:
        """navigate's spec of this episode (``planner`` with the environment's knowledge)."""
        nav = settings.nav
        density = "sparse" if nav.world == "forest" else "-"
        return EpisodeSpec(0, planner, settings.env.knowledge, density, self.barrels, self.scene, nav.planner.learned.k)


def episode_generator(settings: EnvSettings, seed: int) -> np.random.Generator:
    """The generator of the episodes after ``reset(seed=seed)``."""
    return streams.generator("envs/episode", settings.nav.seed, seed)


def draw_episode(settings: EnvSettings, rng: np.random.Generator) -> Episode:
    """The next episode from ``rng``: a barrel count of ``nav.barrels`` and any forest scene, any
    sector pair, or one of a world file's episodes, uniformly."""
    nav = settings.nav
    if nav.world == "forest":
        barrels = int(nav.barrels[int(rng.integers(len(nav.barrels)))])
        return Episode(barrels, int(rng.integers(SCENES)))
    return Episode(0, int(rng.integers(SCENES if nav.world.startswith("sector_") else settings.episodes)))


def chosen_episode(settings: EnvSettings, options: dict[str, Any]) -> Episode:
    """The episode ``reset(options=...)`` names (``scene``, and in the forest ``barrels``,
    default the first count), or a one-line error."""
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise DepthnavError(f"unknown reset option {unknown[0]!r}; give options={{'scene': S}} (and 'barrels' in the "
                            "forest)")
    forest = settings.nav.world == "forest"
    if "barrels" in options and not forest:
        raise DepthnavError(f"reset option 'barrels' is for the forest; world {settings.nav.world} has scenes only")
    scene = options.get("scene", 0)
    barrels = options.get("barrels", settings.nav.barrels[0] if forest else 0)
    for name, value in (("scene", scene), ("barrels", barrels)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise DepthnavError(f"reset option {name!r} must be a non-negative int; got {value!r}")
    if not forest and not settings.nav.world.startswith("sector_") and scene >= settings.episodes:
        raise DepthnavError(f"reset option scene={scene} is out of range; {settings.nav.world} has episodes "
                            f"0..{settings.episodes - 1}")
    return Episode(int(barrels), int(scene))


@dataclass
class EpisodeParts:
    """What one episode is driven with."""

    episode: Episode
    world: World
    knowledge: Any
    route: Route
    renderer: Any
    key: tuple[int, int]
    """The (barrel count, scene) of its random streams (planner sampling, sensor noise)."""


class PartsMaker:
    """Builds each episode's parts as navigate does (:func:`depthnav.navigate.drive_parts.drive_parts`),
    keeping the renderer while the world stays the same (one per thread: an OpenGL renderer
    belongs to the thread that made it)."""

    def __init__(self, settings: EnvSettings) -> None:
        self.settings = settings
        self.renderers = SceneRenderers(settings.nav, settings.embodiment)

    def parts(self, episode: Episode, route_class: type[Route] = Route) -> EpisodeParts:
        """The world, knowledge, route (a ``route_class``) and renderer of ``episode``."""
        nav, embodiment = self.settings.nav, self.settings.embodiment
        spec = episode.spec(self.settings)
        world = spec_world(nav, embodiment, spec)
        drive = drive_parts(nav, embodiment, world, spec, self.renderers, route_class)
        return EpisodeParts(episode, world, drive.knowledge, drive.route, drive.renderer, drive.key)

    def close(self) -> None:
        self.renderers.close()
