"""The episodes of a navigate run, as data: one :class:`EpisodeSpec` per (planner, knowledge, k,
world episode), in the order they are run and written.

Every episode is determined by (seed, density, barrel count, scene index, planner, knowledge, k),
so results do not depend on the number of workers or the engine.
"""

from __future__ import annotations

from dataclasses import dataclass

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.geometry import World
from depthnav.navigate.knowledge import KNOWLEDGE
from depthnav.navigate.local import NEEDS_HEAD
from depthnav.navigate.worlds import episode_world, world_episodes

LEARNED = tuple(name for name, head in NEEDS_HEAD.items() if head == "collision_free")
"""The planners a k sweep varies."""


@dataclass(frozen=True)
class EpisodeSpec:
    episode: int
    planner: str
    knowledge: str
    density: str
    barrels: int
    scene: int
    k: int


def n_world_episodes(cfg: NavigateConfig, embodiment: GenerateConfig) -> int:
    """Start/goal pairs per planner of a sector or file world (0 for the forest)."""
    return 0 if cfg.world == "forest" else world_episodes(cfg, embodiment.robot)


def episode_specs(cfg: NavigateConfig, planners: list[str], ks: list[int] | None,
                  world_episodes: int = 0) -> list[EpisodeSpec]:
    """Every episode to run: in the forest the barrel-count benchmark (or the k sweep on the
    denser forest); in a sector or file world its ``world_episodes`` start/goal pairs."""
    specs: list[EpisodeSpec] = []
    forest = cfg.world == "forest"
    kinds = [kn for kn in KNOWLEDGE if kn in cfg.knowledge]
    counts = cfg.barrels if forest else [0]
    if ks:  # the paper's candidate-count table: learned planners (on the denser forest)
        combos = [(p, kn, "dense" if forest else "-", b, k) for k in ks for p in planners if p in LEARNED
                  for kn in kinds for b in counts]
    else:
        combos = [(p, kn, "sparse" if forest else "-", b, cfg.planner.learned.k) for p in planners
                  for kn in (("none",) if p == "naive" else kinds) for b in counts]
    for planner, knowledge, density, barrels, k in combos:
        for scene in range(cfg.scenes if forest else world_episodes):
            specs.append(EpisodeSpec(len(specs), planner, knowledge, density, barrels, scene, k))
    return specs


def spec_world(cfg: NavigateConfig, embodiment: GenerateConfig, spec: EpisodeSpec) -> World:
    """The world of the episode (its forest scene, or its start/goal pair)."""
    return episode_world(cfg, embodiment.robot, spec.density, spec.barrels, spec.scene)


def check_scenes(cfg: NavigateConfig, embodiment: GenerateConfig, specs: list[EpisodeSpec]) -> None:
    """Fail before any work when a forest's barrels cannot be placed or a world cannot be built."""
    if cfg.world != "forest":
        if specs:
            spec_world(cfg, embodiment, specs[0])
        return
    for density in {s.density for s in specs}:
        for b in cfg.barrels:
            spec_world(cfg, embodiment, EpisodeSpec(0, "", "", density, b, 0, cfg.planner.learned.k))
