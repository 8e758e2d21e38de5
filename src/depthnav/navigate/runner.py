"""Running a navigate run's episodes: the per-process :class:`EpisodeRunner` (models loaded once,
a renderer per world) as an engine task (:mod:`depthnav.engines`: in process, a spawn pool or
dask), and the run directory its rows are written to as episodes finish, in episode order.

The robot, camera and trajectory family are the embodiment the model files carry
(:mod:`depthnav.navigate.models`).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml
from tqdm import tqdm

from depthnav import states
from depthnav import rng as streams
from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml, from_dict
from depthnav.deploy.modelfile import LoadedModel, load_model
from depthnav.engines import Engine, Probe, Task, config_digest, open_engine
from depthnav.errors import DepthnavError
from depthnav.navigate import results
from depthnav.navigate.drive_parts import SceneRenderers, drive_parts
from depthnav.navigate.episode import EpisodeResult, run_episode
from depthnav.navigate.geometry import World
from depthnav.navigate.local import NEEDS_HEAD, make_planner
from depthnav.navigate.models import ModelSetup, check_planner_steps, check_simulated_camera
from depthnav.navigate.record import EpisodeRecorder, RecordTarget, bag_metadata
from depthnav.navigate.routing.route import shortest_length
from depthnav.navigate.worlds.world_file import episodes_yaml
from depthnav.navigate.specs import EpisodeSpec, check_scenes, episode_specs, n_world_episodes, spec_world
from depthnav.paths import prepare_output
from depthnav.provenance import provenance
from depthnav.sensor import make_renderer


WARMUP_DRIVE_S = 2.0
"""Simulated seconds of the warm-up drive before a process's first episode of a planner and
knowledge mode: long enough for a few replannings, looks and steps (every compiled kernel and the
scripted model run once), seconds."""


class EpisodeRunner:
    """Per-process state: the loaded model files and the renderer of the last world."""

    def __init__(self, cfg: NavigateConfig, embodiment: GenerateConfig, models: dict[str, Path],
                 recording: RecordTarget | None = None) -> None:
        self.cfg, self.embodiment, self.recording = cfg, embodiment, recording
        """``recording``: the episodes to write as ROS 2 bags, and where."""
        t0 = time.perf_counter()
        self.models = {head: load_model(path, cfg.threads) for head, path in models.items()}
        for model in self.models.values():
            model.warm_up()
        self._model_warmup = time.perf_counter() - t0
        """Seconds spent loading and warming the models, reported with the first warm-up."""
        self.last_recorder: EpisodeRecorder | None = None
        """The recorder of the last recorded episode (its clocks, for the benchmark)."""
        self._warm: set[tuple[str, str]] = set()
        """(planner, knowledge) pairs this process has warmed up."""
        self.renderers = SceneRenderers(cfg, embodiment)

    def __call__(self, spec: EpisodeSpec) -> tuple[EpisodeSpec, EpisodeResult]:
        return self.run(spec)

    def run(self, spec: EpisodeSpec, record: bool = False) -> tuple[EpisodeSpec, EpisodeResult]:
        """Drive episode ``spec``; ``record`` keeps its path and candidates (for pictures). A
        process's first episode of each planner and knowledge mode is preceded by a short
        warm-up drive of the same world (discarded), so the clocks never time a first call."""
        cfg, embodiment = self.cfg, self.embodiment
        scene = spec_world(cfg, embodiment, spec)
        warmup = 0.0
        if (spec.planner, spec.knowledge) not in self._warm:
            t0 = time.perf_counter()
            self._drive(spec, scene, dataclasses.replace(cfg, timeout=WARMUP_DRIVE_S), False)
            warmup = time.perf_counter() - t0 + self._model_warmup
            self._warm.add((spec.planner, spec.knowledge))
            self._model_warmup = 0.0
        recorder = None
        if self.recording is not None and self.recording.wants(spec.episode):
            recorder = self.last_recorder = EpisodeRecorder(embodiment, scene, cfg.goal_tolerance)
        result = self._drive(spec, scene, cfg, record, recorder)
        result.warmup_seconds = warmup
        result.threads = _inference_threads(list(self.models.values()))
        result.shortest = shortest_length(scene, embodiment.robot, cfg.planner.route.resolution)
        result.solids, result.goal = scene.solids, np.asarray(scene.goal, float)
        if recorder is not None and self.recording is not None:
            model = self.models.get(NEEDS_HEAD.get(spec.planner, ""))
            recorder.write(self.recording.bag(spec.episode), bag_metadata(cfg, spec, result, model))
        return spec, result

    def _drive(self, spec: EpisodeSpec, scene: World, cfg: NavigateConfig, record: bool,
               recorder: EpisodeRecorder | None = None) -> EpisodeResult:
        """One drive of ``spec`` through ``scene`` under ``cfg``, with a fresh planner, knowledge
        and route (the route's first global plan is timed as global planning)."""
        embodiment = self.embodiment
        parts = drive_parts(cfg, embodiment, scene, spec, self.renderers)
        seed = streams.integer_seed("navigate/planner", cfg.seed, *parts.key)
        planner = make_planner(spec.planner, cfg.planner, embodiment, parts.knowledge, scene.goal,
                               self.models.get(NEEDS_HEAD.get(spec.planner, "")), seed, spec.k)
        result = run_episode(cfg, embodiment, planner, parts.renderer, scene, parts.route, record, recorder)
        result.timings["global"] += parts.routing_seconds
        return result


def _inference_threads(models: list[LoadedModel]) -> int:
    """The intra-op threads the models' inference runs on: the count they were loaded with (ONNX
    Runtime's session or torch's), else torch's in this process; 0 without a model."""
    if not models:
        return 0
    if models[0].threads is not None:
        return int(models[0].threads)
    torch = sys.modules.get("torch")
    return int(torch.get_num_threads()) if torch is not None else 0


def driven_worlds(cfg: NavigateConfig, embodiment: GenerateConfig, specs: list[EpisodeSpec]) -> str:
    """``episodes.yaml``: every distinct world of ``specs`` in the order they are first driven
    (the order a replay of the file runs them in), with their streams' keys."""
    seen: dict[tuple[str, int, int], tuple[World, tuple[int, int]]] = {}
    for spec in specs:
        if (spec.density, spec.barrels, spec.scene) not in seen:
            world = spec_world(cfg, embodiment, spec)
            seen[(spec.density, spec.barrels, spec.scene)] = (world, world.key or (spec.barrels, spec.scene))
    worlds, keys = zip(*seen.values())
    return episodes_yaml(list(worlds), list(keys), f"{results.world_label(cfg)} (seed {cfg.seed})")


def episode_runner(config_yaml: str, embodiment_yaml: str, models: dict[str, str],
                   recording: RecordTarget | None = None) -> EpisodeRunner:
    """The task factory every engine's worker calls once."""
    warnings.simplefilter("ignore", FutureWarning)  # TorchScript's deprecation notes, once per worker
    return EpisodeRunner(from_dict(NavigateConfig, yaml.safe_load(config_yaml)),
                         from_dict(GenerateConfig, yaml.safe_load(embodiment_yaml)),
                         {h: Path(p) for h, p in models.items()}, recording)


def run_navigation(cfg: NavigateConfig, setup: ModelSetup, planners: list[str], out: Path,
                   workers: int = 1, ks: list[int] | None = None, overwrite: bool = False,
                   progress: bool = True, resume: bool = False, dask: str | None = None,
                   recording: RecordTarget | None = None,
                   finish: Callable[[list[dict[str, Any]], Path], None] | None = None) -> tuple[list[dict[str, Any]], Path]:
    """Run every episode not yet done into a run directory; returns the rows and that directory
    (``out``, or ``OUT.new`` when overwriting: the caller moves it over ``out`` once complete).
    With ``dask`` (local, local:N or tcp://HOST:PORT) the episodes are tasks on that cluster;
    with ``recording`` the episodes it wants are written as ROS 2 bags where it says. ``finish``
    (rows, directory) writes what else the run holds (the report) before ``episodes.csv`` is
    renamed into place, so a run stopped while it does so stays one ``--resume`` completes."""
    cfg.validate()
    if workers < 1:
        raise DepthnavError(f"--workers must be at least 1; got {workers}")
    cores = os.cpu_count() or 1
    if setup.models and workers * cfg.threads > cores:
        raise DepthnavError(f"--workers {workers} x --threads {cfg.threads} oversubscribes this machine's {cores} "
                            f"cores; lower one of them (e.g. --threads {max(cores // workers, 1)})")
    embodiment = setup.embodiment
    check_simulated_camera(embodiment, "navigate simulates", "use a model trained for such a camera, or run `depthnav "
                           "predict` on this one's images")
    check_planner_steps(cfg, embodiment)
    specs = episode_specs(cfg, planners, ks, n_world_episodes(cfg, embodiment))
    check_scenes(cfg, embodiment, specs)
    if dask is None:
        make_renderer(cfg.renderer, embodiment.robot, embodiment.camera, 0).close()  # a missing OpenGL fails here, once
    with open_engine(workers, dask) as engine:  # reached and checked before anything is written
        models = tuple(Path(p).resolve() for p in setup.models.values())
        writes = recording.directory if recording is not None else None
        engine.check(Probe(config_digest, (NavigateConfig, dump_yaml(cfg)), writes=writes, reads=models))
        return _run_all(cfg, setup, planners, ks, specs, out, overwrite, progress, resume, engine, recording, finish)


def _run_all(cfg: NavigateConfig, setup: ModelSetup, planners: list[str], ks: list[int] | None,
             specs: list[EpisodeSpec], out: Path, overwrite: bool, progress: bool, resume: bool,
             engine: Engine, recording: RecordTarget | None = None,
             finish: Callable[[list[dict[str, Any]], Path], None] | None = None) -> tuple[list[dict[str, Any]], Path]:
    files = results.settings(cfg, setup.embodiment, planners, ks, setup.models)
    if specs:
        files[results.EPISODES] = driven_worlds(cfg, setup.embodiment, specs)
    if resume:
        work, rows = out, results.resumable_rows(out, files)
    else:
        work, rows = prepare_output(out, overwrite=overwrite, directory=True, resumable=True,
                                    inputs=tuple(setup.models.values())), []
        results.write_settings(work, files, setup.forced, cfg.seed)
    if recording is not None:
        recording.require_bags(range(len(rows)))
    pending = specs[len(rows):]
    task = Task(episode_runner, (dump_yaml(cfg), dump_yaml(setup.embodiment),
                                 {h: str(Path(p).resolve()) for h, p in setup.models.items()}, recording))
    bar = tqdm(total=len(specs), initial=len(rows), unit="episode", desc="navigate", disable=not progress)
    # Rows are appended as episodes finish (in episode order) to a .partial file, renamed when
    # the run is complete: a killed run keeps what it finished and leaves nothing that looks done.
    partial = work / results.PARTIAL
    try:
        with open(partial, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=results.CSV_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
            for spec, result in engine.map(task, pending, ordered=True):
                if cfg.record_states:  # before the row: a kept row always has its states
                    states.write_part(work, _episode_states(cfg, spec, result))
                rows.append(results.row(cfg, spec, result))
                writer.writerow(rows[-1])
                fh.flush()
                bar.update(1)
    finally:
        bar.close()
    if cfg.record_states:
        _assemble_states(work, len(specs), files)
    if finish is not None:
        finish(rows, work)
    partial.replace(work / results.FINAL)  # the run is complete only now
    return rows, work


def _episode_states(cfg: NavigateConfig, spec: EpisodeSpec, result: EpisodeResult) -> states.EpisodeStates:
    """What ``RUN/states.h5`` keeps of one finished episode."""
    assert result.solids is not None
    return states.EpisodeStates(spec.episode, spec.planner, spec.knowledge, results.world_label(cfg), spec.density,
                                spec.barrels, spec.scene, result.outcome, np.asarray(result.goal, float),
                                result.solids, np.asarray(result.states, float).reshape(-1, len(states.STATE_COLUMNS)))


def _assemble_states(work: Path, n_episodes: int, files: dict[str, str]) -> None:
    """Gather the episodes' states into ``RUN/states.h5``, naming the run's settings (already
    done when a run stopped after it, before its report: its parts are gone, the file is there)."""
    if not (work / states.PARTS_DIR).is_dir() and (work / states.STATES_FILE).is_file():
        return
    missing = states.missing_parts(work, n_episodes)
    if missing:
        raise DepthnavError(f"{work} lacks the recorded states of episode {missing[0]} (and {len(missing) - 1} more); "
                            "rerun with --overwrite")
    run = yaml.safe_load(files["run.yaml"])
    nav = yaml.safe_load(files["config.yaml"])
    states.assemble(work, n_episodes, {**provenance(seed=nav["seed"]), "run": run, "world": nav["world"],
                                       "renderer": nav["renderer"], "sensor_noise": nav["sensor_noise"]})
