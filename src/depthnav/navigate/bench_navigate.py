"""The navigation benchmark: planning time per replanning of every planner, split into model
inference, trajectory generation and collision checking, all measured in the same run.

Timing does not depend on the weights, so the models are freshly initialised networks of the
chosen architecture behind the same wrapper the exported files hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.deploy.modelfile import LoadedModel, in_memory_model, world_metadata
from depthnav.deploy.wrapper import DeployedModel
from depthnav.learn.checkpoint import untrained_model
from depthnav.navigate.episode import run_episode
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.planners import NEEDS_HEAD, PLANNERS, make_planner
from depthnav.navigate.route import Route
from depthnav.navigate.runner import KNOWLEDGE, EpisodeRunner, EpisodeSpec, spec_world


@dataclass
class NavBench:
    arch: str
    barrels: int
    scenes: int
    rows: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)

    def targets(self) -> list[Target]:
        """None: the planning times are reported, not held to a limit."""
        return []


def _fresh_model(world: GenerateConfig, head: str, arch: str) -> LoadedModel:
    torch.manual_seed(0)
    model = in_memory_model(DeployedModel(untrained_model(arch, head, world)).eval(),
                            world_metadata(world, head, arch))
    model.warm_up()
    return model


def run_benchmark(arch: str = "compact", barrels: int = 5, scenes: int = 3) -> NavBench:
    """Planning time per replanning of every planner over ``scenes`` scenes of ``barrels`` barrels."""
    require_arch(arch)
    require_count("barrels", barrels, minimum=0)
    require_count("scenes", scenes)
    cfg, world = NavigateConfig(barrels=[barrels], scenes=scenes), GenerateConfig()
    models = {head: _fresh_model(world, head, arch) for head in ("collision_free", "best_angle")}
    runner = EpisodeRunner(cfg, world, {})
    bench = NavBench(arch, barrels, scenes)
    for name in PLANNERS:
        for kind in (("perception",) if name == "naive" else KNOWLEDGE):
            totals = {"inference": 0.0, "generation": 0.0, "checking": 0.0, "total": 0.0, "checked": 0.0}
            replans = 0
            for scene in range(scenes):
                spec = EpisodeSpec(0, name, kind, "sparse", barrels, scene, cfg.planner.k)
                knowledge = make_knowledge(kind, world, cfg.forest.bounds, cfg.planner)
                planner = make_planner(name, cfg, world, knowledge, models.get(NEEDS_HEAD.get(name, "")), scene)
                where = spec_world(cfg, world, spec)
                route = Route(where, world.robot, cfg.planner.global_resolution, cfg.planner.lookahead,
                      cfg.planner.path_clearance)
                result = run_episode(cfg, world, planner, runner.renderer(where), where, route)
                for key in ("inference", "generation", "checking"):
                    totals[key] += result.timings[key]
                totals["total"] += result.planning_seconds
                totals["checked"] += result.trajectories_checked
                replans += result.replannings
            bench.rows[(name, "none" if name == "naive" else kind)] = {
                k: (1000.0 * v / max(replans, 1) if k != "checked" else v / max(replans, 1)) for k, v in totals.items()}
    return bench


def format_report(b: NavBench) -> str:
    lines = [f"navigation benchmark: {b.arch} models, {b.barrels} barrels, {b.scenes} scenes; ms per replanning",
             f"  {'planner':<18}{'knowledge':<11}{'checked':>8}{'inference':>11}{'generation':>12}"
             f"{'checking':>10}{'total*':>9}"]
    for (name, kind), r in b.rows.items():
        lines.append(f"  {name:<18}{kind:<11}{r['checked']:>8.1f}{r['inference']:>11.2f}{r['generation']:>12.2f}"
                     f"{r['checking']:>10.2f}{r['total']:>9.2f}")
    lines.append("  * total also holds rendering the depth image and updating the cost map")
    return "\n".join(lines)
