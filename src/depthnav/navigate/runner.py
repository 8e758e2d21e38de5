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
import os
import signal
import sys
import warnings
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml
from tqdm import tqdm

from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml, from_dict, load_config
from depthnav.config.noise import resolve_noise
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.navigate.episode import EpisodeResult, run_episode
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.models import (ModelSetup, check_planner_steps, resolve_models, resolve_planners,
                                      split_overrides)
from depthnav import objects
from depthnav.navigate.planners import NEEDS_HEAD, make_planner
from depthnav.navigate.route import Route, shortest_length
from depthnav.navigate.world import World, check_world_name, episode_world, world_episodes
from depthnav.navigate import results
from depthnav.noise import NoisyRenderer, SensorNoise
from depthnav import rng as streams
from depthnav.paths import OutputLock, aside, prepare_output, replace_directory, require_new_file
from depthnav.scene import world_mjcf
from depthnav.sensor import make_renderer

KNOWLEDGE = ("perception", "costmap")


def n_world_episodes(cfg: NavigateConfig, world: GenerateConfig) -> int:
    """Start/goal pairs per planner of a sector or file world (0 for the forest)."""
    return 0 if cfg.world == "forest" else world_episodes(cfg, world.robot)


@dataclass(frozen=True)
class EpisodeSpec:
    episode: int
    planner: str
    knowledge: str
    density: str
    barrels: int
    scene: int
    k: int


def episode_specs(cfg: NavigateConfig, planners: list[str], ks: list[int] | None,
                  world_episodes: int = 0) -> list[EpisodeSpec]:
    """Every episode to run: in the forest the barrel-count benchmark (or the k sweep on the
    denser forest); in a sector or file world its ``world_episodes`` start/goal pairs."""
    specs: list[EpisodeSpec] = []
    forest = cfg.world == "forest"
    learned = ("learned_to_goal", "learned_gaussian")
    kinds = [kn for kn in KNOWLEDGE if kn in cfg.knowledge]
    if ks:  # the paper's candidate-count table: learned planners (on the denser forest)
        combos = [(p, kn, "dense" if forest else "-", b, k) for k in ks for p in planners if p in learned
                  for kn in kinds for b in (cfg.barrels if forest else [0])]
    else:
        combos = [(p, kn, "sparse" if forest else "-", b, cfg.planner.k) for p in planners
                  for kn in (("none",) if p == "naive" else kinds) for b in (cfg.barrels if forest else [0])]
    for planner, knowledge, density, barrels, k in combos:
        for scene in range(cfg.scenes if forest else world_episodes):
            specs.append(EpisodeSpec(len(specs), planner, knowledge, density, barrels, scene, k))
    return specs


def spec_world(cfg: NavigateConfig, world: GenerateConfig, spec: EpisodeSpec) -> World:
    """The world of the episode (its scene, or its start/goal pair)."""
    return episode_world(cfg, world.robot, spec.density, spec.barrels, spec.scene)


def scene_mjcf(scene: World, world: GenerateConfig) -> str:
    """The MJCF of an episode's world with the robot and its camera (openable in MuJoCo's viewer)."""
    return world_mjcf(objects.mjcf_geoms(scene.solids), world.robot, world.camera, f"depthnav_{scene.name}")


class EpisodeRunner:
    """Per-process state: the loaded model files and the renderer of the last world."""

    def __init__(self, cfg: NavigateConfig, world: GenerateConfig, models: dict[str, Path]) -> None:
        from depthnav.deploy.modelfile import load_model

        self.cfg, self.world = cfg, world
        self.models = {head: load_model(path, cfg.threads) for head, path in models.items()}
        for model in self.models.values():
            model.warm_up()
        self._mjcf: str | None = None
        self._renderer: Any = None
        noise = resolve_noise(cfg.sensor_noise, "sensor_noise")
        self.noise = SensorNoise(noise, world.camera, "navigate/noise", cfg.seed) if noise.active else None

    def renderer(self, scene: World) -> Any:
        """A renderer of ``scene``'s model (reused while the world stays the same)."""
        mjcf = scene_mjcf(scene, self.world)
        if mjcf != self._mjcf:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = make_renderer(self.cfg.renderer, self.world.robot, self.world.camera, 0, mjcf)
            self._mjcf = mjcf
        return self._renderer

    def run(self, spec: EpisodeSpec, record: bool = False) -> tuple[EpisodeSpec, EpisodeResult]:
        cfg = self.cfg
        if spec.k != cfg.planner.k:
            cfg = copy.deepcopy(cfg)
            cfg.planner.k = spec.k
        scene = spec_world(cfg, self.world, spec)
        kind = "perception" if spec.knowledge == "none" else spec.knowledge
        knowledge = make_knowledge(kind, self.world, scene.bounds, cfg.planner)
        seed = streams.integer_seed("navigate/planner", cfg.seed, spec.barrels, spec.scene)
        planner = make_planner(spec.planner, cfg, self.world, knowledge,
                               self.models.get(NEEDS_HEAD.get(spec.planner, "")), seed)
        route = Route(scene, self.world.robot, cfg.planner.global_resolution, cfg.planner.lookahead,
                      cfg.planner.path_clearance)
        renderer = self.renderer(scene)
        if self.noise is not None:  # the same scene gives every planner the same noise stream
            renderer = NoisyRenderer(renderer, self.noise, spec.barrels, spec.scene)
        result = run_episode(cfg, self.world, planner, renderer, scene, route, record)
        result.threads = _inference_threads() if self.models else 0
        result.shortest = shortest_length(scene, self.world.robot, cfg.planner.global_resolution)
        return spec, result


def _inference_threads() -> int:
    """The intra-op threads torch uses in this process (0 when torch is not loaded)."""
    torch = sys.modules.get("torch")
    return int(torch.get_num_threads()) if torch is not None else 0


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
    """Fail before any work when a forest's barrels cannot be placed or a world cannot be built."""
    if cfg.world != "forest":
        if specs:
            spec_world(cfg, world, specs[0])
        return
    for density in {s.density for s in specs}:
        for b in cfg.barrels:
            spec_world(cfg, world, EpisodeSpec(0, "", "", density, b, 0, cfg.planner.k))


def run_navigation(cfg: NavigateConfig, setup: ModelSetup, planners: list[str], out: Path,
                   workers: int = 1, ks: list[int] | None = None, overwrite: bool = False,
                   progress: bool = True, resume: bool = False,
                   dask: str | None = None) -> tuple[list[dict[str, Any]], Path]:
    """Run every episode not yet done into a run directory; returns the rows and that directory
    (``out``, or ``OUT.new`` when overwriting: the caller moves it over ``out`` once complete).
    With ``dask`` (local, local:N or tcp://HOST:PORT) the episodes are tasks on that cluster."""
    cfg.validate()
    if workers < 1:
        raise DepthnavError(f"--workers must be at least 1; got {workers}")
    cores = os.cpu_count() or 1
    if setup.models and workers * cfg.threads > cores:
        raise DepthnavError(f"--workers {workers} x --threads {cfg.threads} oversubscribes this machine's {cores} "
                            f"cores; lower one of them (e.g. --threads {max(cores // workers, 1)})")
    world = setup.world
    check_planner_steps(cfg, world)
    specs = episode_specs(cfg, planners, ks, n_world_episodes(cfg, world))
    check_scenes(cfg, world, specs)
    if dask is None:
        make_renderer(cfg.renderer, world.robot, world.camera, 0).close()  # a missing OpenGL fails here, once
    with ExitStack() as engine:
        client = None
        if dask is not None:  # reached and checked before anything is written
            from depthnav.generate.engine_dask import check_workers, dask_client

            client = engine.enter_context(dask_client(dask))
            check_workers(client, dump_yaml(cfg), None, tuple(Path(p).resolve() for p in setup.models.values()))
        return _run_all(cfg, setup, planners, ks, specs, out, workers, overwrite, progress, resume, client)


def _run_all(cfg: NavigateConfig, setup: ModelSetup, planners: list[str], ks: list[int] | None,
             specs: list[EpisodeSpec], out: Path, workers: int, overwrite: bool, progress: bool, resume: bool,
             client: Any) -> tuple[list[dict[str, Any]], Path]:
    world = setup.world
    files = results.settings(cfg, world, planners, ks, setup.models)
    if resume:
        work, rows = out, results.resumable_rows(out, files)
    else:
        work, rows = prepare_output(out, overwrite=overwrite, directory=True, resumable=True,
                                    inputs=tuple(setup.models.values())), []
        results.write_settings(work, files, setup.forced, cfg.seed)
    pending = specs[len(rows):]
    init_args = (dump_yaml(cfg), dump_yaml(world), {h: str(Path(p).resolve()) for h, p in setup.models.items()})
    finished: Iterable[tuple[EpisodeSpec, EpisodeResult]]
    bar = tqdm(total=len(specs), initial=len(rows), unit="episode", desc="navigate", disable=not progress)
    if client is not None and pending:
        from depthnav.generate.engine_dask import run_episodes

        finished, pool = run_episodes(client, *init_args, pending), None
    elif workers == 1 or not pending:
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
             resume: bool = False, save_mjcf: Path | None = None, dask: str | None = None) -> str:
    """`depthnav navigate`: resolve the models and their world, run every episode (or, with
    ``resume``, those an interrupted run left), write the report; returns the text to print
    (notes and warnings go to stderr)."""
    from depthnav.navigate import report

    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    nav_overrides, world_overrides = split_overrides(overrides)
    cfg = load_config(NavigateConfig, config, nav_overrides)
    check_world_name(cfg.world)
    if save_mjcf is not None:
        require_new_file(save_mjcf, "--save-mjcf", (".xml", ".mjcf"), ())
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
    specs = episode_specs(cfg, chosen, k_list, n_world_episodes(cfg, setup.world))
    if episode is not None and not 0 <= episode < len(specs):
        raise DepthnavError(f"--episode {episode} is out of range; this run has episodes 0..{len(specs) - 1}")
    gx, gy = cfg.forest.goal
    if cfg.world == "forest" and gx <= 0:
        warned.append(f"warning: forest.goal ({gx}, {gy}) lies behind the start (the robot faces +x): the planners "
                      "must first turn round, which the paper's forest never asks of them")
    for line in warned + notes:
        print(line, file=sys.stderr)
    with OutputLock(out):
        replacing = overwrite and out.exists()
        try:
            rows, work = run_navigation(cfg, setup, chosen, out, workers, k_list, overwrite, resume=resume, dask=dask)
            text = report.write_report(rows, work)
            if episode is not None:
                runner = EpisodeRunner(cfg, setup.world, setup.models)
                spec = specs[episode]
                _, result = runner.run(spec, record=True)
                png = work / f"episode_{episode}.png"
                scene = spec_world(cfg, setup.world, spec)
                where = (f"{spec.barrels} barrels, scene {spec.scene}" if cfg.world == "forest"
                         else f"{results.world_label(cfg)}, pair {spec.scene}")
                report.episode_plot(scene, cfg.goal_tolerance, result,
                                    f"episode {episode}: {spec.planner} ({spec.knowledge}), {where}", png,
                                    result.route)
                text += f"\nepisode {episode} drawn to {out / png.name}"
            if save_mjcf is not None:
                spec = specs[episode if episode is not None else 0]
                save_mjcf.write_text(scene_mjcf(spec_world(cfg, setup.world, spec), setup.world))
                text += f"\nworld of episode {spec.episode} written to {save_mjcf} (open it in MuJoCo's viewer)"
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
