"""An environment's settings from ``gymnasium.make``'s keywords, resolved as `depthnav navigate`
resolves its command line: a navigate YAML (``config``), ``--set``-style ``overrides``, the named
options (``barrels``, ``sensor_noise``, ``renderer``, ``world``) winning over them, and the robot,
camera, trajectory family and labels from the model file (``model``, :mod:`depthnav.navigate.models`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from depthnav.config import GenerateConfig, NavigateConfig, collect_overrides, load_config
from depthnav.envs.config import EnvConfig, RewardConfig, env_config
from depthnav.errors import DepthnavError
from depthnav.navigate.models import check_planner_steps, check_simulated_camera, resolve_models, split_overrides
from depthnav.navigate.specs import EpisodeSpec, n_world_episodes, spec_world
from depthnav.navigate.worlds import check_world_name


@dataclass
class EnvSettings:
    """Everything one environment is built from (all plain data: a subprocess rebuilds it from
    the same keywords)."""

    nav: NavigateConfig
    embodiment: GenerateConfig
    env: EnvConfig
    model: Path | None
    """The model file whose embodiment is used (None: the paper's defaults)."""
    episodes: int
    """Start/goal pairs of a sector or file world (0 for the forest, whose scenes are unbounded)."""
    extent: float
    """The diagonal of the world's floor, metres: no goal or carrot is farther from the robot."""


def _barrel_override(barrels: int | Sequence[int] | str | None) -> str | None:
    """``barrels=`` as navigate's ``--barrels`` value (a comma list)."""
    if barrels is None:
        return None
    if isinstance(barrels, str):
        return barrels
    counts = [barrels] if isinstance(barrels, int) else list(barrels)
    if not counts or not all(isinstance(b, int) and not isinstance(b, bool) for b in counts):
        raise DepthnavError(f"barrels must be a count or a list of counts, e.g. barrels=[5, 7]; got {barrels!r}")
    return "[" + ",".join(str(b) for b in counts) + "]"


def resolve(world: str, model: str | Path | None = None, config: str | Path | None = None,
            overrides: Sequence[str] = (), barrels: int | Sequence[int] | str | None = None,
            knowledge: str = "perception", sensor_noise: str | None = None, renderer: str | None = None,
            action: str = "angle", reward: RewardConfig | dict | None = None, no_return: str = "inf",
            force: bool = False) -> EnvSettings:
    """The settings of an environment of ``world`` (forest, sector_sparse, sector_dense or a
    YAML world file), checked before anything is built.

    Raises:
        DepthnavError: one line naming the keyword and the fix (an unknown world, a missing world
            or model file, a bad override or weight, a model for another camera).
    """
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise DepthnavError(f"overrides must be a list of key=value strings, e.g. ['planner.learned.k=3']; "
                            f"got {overrides!r}")
    nav_overrides, embodiment_overrides = split_overrides(list(overrides))
    if any(o.split("=", 1)[0].strip() == "world" for o in nav_overrides):
        raise DepthnavError("the world comes from the environment id (or World-v0's world= keyword), not from "
                            "overrides; drop world=... from overrides")
    named = collect_overrides(nav_overrides, world=world, barrels=_barrel_override(barrels),
                              sensor_noise=sensor_noise, renderer=renderer)
    nav = load_config(NavigateConfig, Path(config) if config is not None else None, named)
    check_world_name(nav.world)
    if barrels is not None and nav.world != "forest":
        raise DepthnavError(f"barrels= is the forest's; world {nav.world} has its own objects (drop barrels=)")
    env = env_config(action, knowledge, no_return, reward)
    setup, warned = resolve_models([Path(model)] if model is not None else [], embodiment_overrides, force)
    for line in warned:
        warnings.warn(line.removeprefix("warning: "), stacklevel=3)
    embodiment = setup.embodiment
    check_simulated_camera(embodiment, "the environments simulate", "use a model trained for such a camera")
    check_planner_steps(nav, embodiment)
    episodes = n_world_episodes(nav, embodiment)
    # Build one world now, so a forest that cannot be placed or a bad world file fails here.
    forest = nav.world == "forest"
    world = spec_world(nav, embodiment, EpisodeSpec(0, "", env.knowledge, "sparse" if forest else "-",
                                                    nav.barrels[0] if forest else 0, 0, nav.planner.learned.k))
    x0, x1, y0, y1 = world.bounds
    return EnvSettings(nav, embodiment, env, Path(model) if model is not None else None, episodes,
                       float(math.hypot(x1 - x0, y1 - y0)))


def describe(settings: EnvSettings) -> dict[str, Any]:
    """A short description for ``repr`` and the benchmark's header."""
    nav = settings.nav
    return {"world": nav.world, "barrels": nav.barrels if nav.world == "forest" else None,
            "action": settings.env.action, "knowledge": settings.env.knowledge, "renderer": nav.renderer,
            "sensor_noise": nav.sensor_noise, "model": str(settings.model) if settings.model else None}
