"""`depthnav navigate`: the barrel-forest benchmark of learned informed sampling against
exhaustive search, run in parallel processes, written as CSV, a summary table and PNGs.

Every episode is determined by (seed, density, barrel count, scene index, planner, knowledge,
k), so results do not depend on the number of workers. The robot, camera and trajectory family
come from the model files (:mod:`depthnav.navigate.models`).
"""

from __future__ import annotations

import copy
import csv
import multiprocessing as mp
import signal
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml
from tqdm import tqdm

from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml, from_dict, load_config
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.navigate.episode import EpisodeResult, run_episode
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.models import (ModelSetup, check_planner_steps, resolve_models, resolve_planners,
                                      split_overrides)
from depthnav.navigate.planners import NEEDS_HEAD, LocalPlanner
from depthnav.navigate.world import sample_forest, scene_rng
from depthnav.navigate import results
from depthnav.paths import OutputLock, aside, prepare_output, replace_directory
from depthnav.sensor import make_renderer

KNOWLEDGE = ("perception", "costmap")
@dataclass(frozen=True)
class EpisodeSpec:
    episode: int
    planner: str
    knowledge: str
    density: str
    barrels: int
    scene: int
    k: int


def episode_specs(cfg: NavigateConfig, planners: list[str], ks: list[int] | None) -> list[EpisodeSpec]:
    """Every episode to run: the barrel-count benchmark, or the k sweep on the dense forest."""
    specs: list[EpisodeSpec] = []
    if ks:  # the paper's candidate-count table: learned planners on the denser forest
        combos = [(p, kn, "dense", b, k) for k in ks for p in planners if p in ("learned_to_goal", "learned_gaussian")
                  for kn in KNOWLEDGE for b in cfg.barrels]
    else:
        combos = [(p, kn, "sparse", b, cfg.planner.k) for p in planners
                  for kn in (("none",) if p == "naive" else KNOWLEDGE) for b in cfg.barrels]
    for planner, knowledge, density, barrels, k in combos:
        for scene in range(cfg.scenes):
            specs.append(EpisodeSpec(len(specs), planner, knowledge, density, barrels, scene, k))
    return specs


def scene_barrels(cfg: NavigateConfig, world: GenerateConfig, spec: EpisodeSpec) -> np.ndarray:
    """(n, 4) barrels of the episode's scene, metres."""
    return sample_forest(cfg.forest, world.robot, spec.barrels,
                         scene_rng(cfg.seed, spec.density, spec.barrels, spec.scene), spec.density == "dense")


class EpisodeRunner:
    """Per-process state: the renderer and the loaded model files."""

    def __init__(self, cfg: NavigateConfig, world: GenerateConfig, models: dict[str, Path]) -> None:
        from depthnav.deploy.modelfile import load_model

        self.cfg, self.world = cfg, world
        self.most = max(cfg.barrels + [0])
        self.renderer = make_renderer(cfg.renderer, world.robot, world.camera, self.most)
        self.models = {head: load_model(path) for head, path in models.items()}
        for model in self.models.values():
            model.warm_up()

    def run(self, spec: EpisodeSpec, record: bool = False) -> tuple[EpisodeSpec, EpisodeResult]:
        cfg = self.cfg
        if spec.k != cfg.planner.k:
            cfg = copy.deepcopy(cfg)
            cfg.planner.k = spec.k
        barrels = scene_barrels(cfg, self.world, spec)
        renderer = self.renderer if len(barrels) == self.most else _PaddedRenderer(self.renderer, self.most)
        kind = "perception" if spec.knowledge == "none" else spec.knowledge
        knowledge = make_knowledge(kind, self.world, cfg.forest, cfg.planner)
        planner = LocalPlanner(spec.planner, cfg, self.world, knowledge, self.models.get(NEEDS_HEAD.get(spec.planner, "")))
        return spec, run_episode(cfg, self.world, planner, renderer, barrels, record)


class _PaddedRenderer:
    """Renders fewer barrels with the one model built for the most, parking the rest far away."""

    def __init__(self, renderer: Any, n: int) -> None:
        self.renderer, self.n = renderer, n

    def render(self, obstacles: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
        padded = np.tile([[1000.0, 1000.0, 0.2, 0.5]], (self.n, 1))
        padded[: len(obstacles)] = obstacles
        return self.renderer.render(padded, pose)


_RUNNER: EpisodeRunner | None = None


def _init(config_yaml: str, world_yaml: str, models: dict[str, str]) -> None:
    global _RUNNER
    if mp.parent_process() is not None:  # a pool worker: Ctrl-C reaches the main process, which stops the pool
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    warnings.simplefilter("ignore", FutureWarning)
    _RUNNER = EpisodeRunner(from_dict(NavigateConfig, yaml.safe_load(config_yaml)),
                            from_dict(GenerateConfig, yaml.safe_load(world_yaml)),
                            {h: Path(p) for h, p in models.items()})


def _run(spec: EpisodeSpec) -> tuple[EpisodeSpec, EpisodeResult]:
    assert _RUNNER is not None
    return _RUNNER.run(spec)


def check_scenes(cfg: NavigateConfig, world: GenerateConfig, specs: list[EpisodeSpec]) -> None:
    """Fail before any work when the barrels of a forest cannot be placed."""
    for density in {s.density for s in specs}:
        for b in cfg.barrels:
            scene_barrels(cfg, world, EpisodeSpec(0, "", "", density, b, 0, cfg.planner.k))


def run_navigation(cfg: NavigateConfig, setup: ModelSetup, planners: list[str], out: Path,
                   workers: int = 1, ks: list[int] | None = None, overwrite: bool = False,
                   progress: bool = True, resume: bool = False) -> tuple[list[dict[str, Any]], Path]:
    """Run every episode not yet done into a run directory; returns the rows and that directory
    (``out``, or ``OUT.new`` when overwriting: the caller moves it over ``out`` once complete)."""
    cfg.validate()
    if workers < 1:
        raise DepthnavError(f"--workers must be at least 1; got {workers}")
    world = setup.world
    check_planner_steps(cfg, world)
    specs = episode_specs(cfg, planners, ks)
    check_scenes(cfg, world, specs)
    make_renderer(cfg.renderer, world.robot, world.camera, 0).close()  # a missing OpenGL fails here, once
    files = results.settings(cfg, world, planners, ks, setup.models)
    if resume:
        work, rows = out, results.resumable_rows(out, files)
    else:
        work, rows = prepare_output(out, overwrite=overwrite, directory=True, resumable=True,
                                    inputs=tuple(setup.models.values())), []
        results.write_settings(work, files, setup.forced, cfg.seed)
    pending = specs[len(rows):]
    init_args = (dump_yaml(cfg), dump_yaml(world), {h: str(p) for h, p in setup.models.items()})
    finished: Iterable[tuple[EpisodeSpec, EpisodeResult]]
    bar = tqdm(total=len(specs), initial=len(rows), unit="episode", desc="navigate", disable=not progress)
    if workers == 1 or not pending:
        _init(*init_args)
        finished, pool = map(_run, pending), None
    else:
        pool = mp.get_context("spawn").Pool(min(workers, len(pending)), initializer=_init, initargs=init_args)
        finished = pool.imap(_run, pending)
    # Rows are appended as episodes finish (in episode order) to a .partial file, renamed when
    # the run is complete: a killed run keeps what it finished and leaves nothing that looks done.
    partial = work / results.PARTIAL
    try:
        with open(partial, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=results.CSV_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
            for spec, result in finished:
                rows.append(results.row(cfg, spec, result))
                writer.writerow(rows[-1])
                fh.flush()
                bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
    partial.replace(work / results.FINAL)
    return rows, work


def navigate(config: Path | None, overrides: list[str], model_paths: list[Path], planners: str, out: Path,
             workers: int, ks: str | None, episode: int | None, force: bool, overwrite: bool,
             resume: bool = False) -> str:
    """`depthnav navigate`: resolve the models and their world, run every episode (or, with
    ``resume``, those an interrupted run left), write the report; returns the text to print
    (notes and warnings go to stderr)."""
    from depthnav.navigate import report

    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    nav_overrides, world_overrides = split_overrides(overrides)
    cfg = load_config(NavigateConfig, config, nav_overrides)
    try:
        k_list = [int(v) for v in ks.split(",")] if ks else None
    except ValueError:
        raise DepthnavError(f"--k {ks!r} must be a comma list of candidate counts, e.g. 2,3,5,7") from None
    setup, warned = resolve_models(model_paths, world_overrides, force)
    n_angles = setup.world.trajectory.n_angles
    for k in (k_list or []) + [cfg.planner.k]:
        if not 1 <= k <= n_angles:
            raise DepthnavError(f"candidate count k={k} must be in 1..{n_angles} (the model's angles); "
                                "fix --k or planner.k")
    if k_list is not None and len(set(k_list)) != len(k_list):
        raise DepthnavError(f"--k {ks!r} gives a candidate count twice; give each once")
    chosen, notes = resolve_planners(planners, setup.models)
    specs = episode_specs(cfg, chosen, k_list)
    if episode is not None and not 0 <= episode < len(specs):
        raise DepthnavError(f"--episode {episode} is out of range; this run has episodes 0..{len(specs) - 1}")
    for line in warned + notes:
        print(line, file=sys.stderr)
    with OutputLock(out):
        replacing = overwrite and out.exists()
        try:
            rows, work = run_navigation(cfg, setup, chosen, out, workers, k_list, overwrite, resume=resume)
            text = report.write_report(rows, work)
            if episode is not None:
                runner = EpisodeRunner(cfg, setup.world, setup.models)
                spec = specs[episode]
                _, result = runner.run(spec, record=True)
                png = work / f"episode_{episode}.png"
                report.episode_plot(cfg, scene_barrels(cfg, setup.world, spec), result,
                                    f"episode {episode}: {spec.planner} ({spec.knowledge}), {spec.barrels} "
                                    f"barrels, scene {spec.scene}", png)
                text += f"\nepisode {episode} drawn to {out / png.name}"
        except KeyboardInterrupt as exc:
            with interrupts_held():  # a second Ctrl-C must not cut this line short
                where = aside(out) if replacing else out
                old = f"; the old {out} is unchanged" if replacing else ""
                how = ("rerun with --overwrite to start the new run again" if replacing
                       else "rerun the same command with --resume to finish")
                raise Interrupted(f"finished episodes are kept in {where / results.PARTIAL}{old}; {how}",
                                  signal_name(exc)) from None
        replace_directory(work, out)
    return text.replace(str(work), str(out))
