"""`depthnav navigate`: the closed-loop benchmark of the learned planners against exhaustive
search, DWA and MPPI in the barrel forest, the Sector Worlds or a world file; written as CSV, a
summary table, PNGs and ``episodes.yaml`` (the worlds it drove, replayable with ``--world``)."""

from __future__ import annotations

import shutil
import sys
from contextlib import nullcontext
from pathlib import Path

from depthnav.config import NavigateConfig, load_config, parse_override
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.navigate import plots, report, results
from depthnav.navigate.models import (ModelSetup, check_planner_steps, resolve_models, resolve_planners,
                                     split_overrides)
from depthnav.navigate.record import RecordTarget
from depthnav.navigate.drive_parts import scene_mjcf
from depthnav.navigate.runner import EpisodeRunner, run_navigation
from depthnav.navigate.specs import LEARNED, EpisodeSpec, episode_specs, n_world_episodes, spec_world
from depthnav.navigate.worlds import check_world_name
from depthnav.paths import OutputLock, aside, replace_directory, require_new_file, require_writable


def _candidate_counts(ks: str | None, default: int, n_angles: int) -> list[int] | None:
    """The ``--k`` sweep's counts (None without one), each checked against the model's angles."""
    try:
        k_list = [int(v) for v in ks.split(",")] if ks else None
    except ValueError:
        raise DepthnavError(f"--k {ks!r} must be a comma list of candidate counts, e.g. 2,3,5,7") from None
    for k in (k_list or []) + [default]:
        if not 1 <= k <= n_angles:
            raise DepthnavError(f"candidate count k={k} must be in 1..{n_angles} (the model's angles); "
                                "fix --k or planner.learned.k")
    if k_list is not None and len(set(k_list)) != len(k_list):
        raise DepthnavError(f"--k {ks!r} gives a candidate count twice; give each once")
    return k_list


def _check_forest_flags(cfg: NavigateConfig, nav_overrides: list[str]) -> None:
    """Refuse --barrels, --scenes and forest.* in a world that is not the forest: it has its own
    objects and episodes."""
    forest_only = [key for key, _ in map(parse_override, nav_overrides) if key[0] in ("barrels", "scenes", "forest")]
    if cfg.world != "forest" and forest_only:
        flag = f"--set {'.'.join(forest_only[0])}" if len(forest_only[0]) > 1 else f"--{forest_only[0][0]}"
        raise DepthnavError(f"{flag} is the forest's; world {cfg.world} has its own objects and episodes: drop it")


def _check_sweep(ks: str | None, k_list: list[int] | None, planners: str, chosen: list[str]) -> list[str]:
    """The warning lines of a ``--k`` sweep: it runs the learned planners only (their candidate
    count k), so a --k with none of them chosen is refused (the run would have no episode), and
    the other planners named in --planners are warned about (they are not run)."""
    if k_list is None:
        return []
    learned = [p for p in chosen if p in LEARNED]
    others = [p for p in chosen if p not in LEARNED]
    if not learned:
        raise DepthnavError(f"--k {ks} sweeps the candidate count of the learned planners ({', '.join(LEARNED)}); "
                            f"none of the planners to run ({', '.join(chosen)}) uses k: add one of them (with a "
                            "collision_free --model) or drop --k")
    if others and planners != "all":
        one = len(others) == 1
        return [f"warning: --k {ks} runs the k sweep of the learned planners only; {', '.join(others)} "
                f"{'is' if one else 'are'} not run (drop --k to run {'it' if one else 'them'})"]
    return []


def _extras(cfg: NavigateConfig, setup: ModelSetup, specs: list[EpisodeSpec], work: Path, out: Path,
            episode: int | None, save_mjcf: Path | None) -> str:
    """The picture of ``--episode`` and the MJCF of ``--save-mjcf``; the lines saying where."""
    text = ""
    if episode is not None:
        spec = specs[episode]
        _, result = EpisodeRunner(cfg, setup.embodiment, setup.models).run(spec, record=True)
        png = work / f"episode_{episode}.png"
        where = (f"{spec.barrels} barrels, scene {spec.scene}" if cfg.world == "forest"
                 else f"{results.world_label(cfg)}, pair {spec.scene}")
        plots.episode_plot(spec_world(cfg, setup.embodiment, spec), cfg.goal_tolerance, result,
                            f"episode {episode}: {spec.planner} ({spec.knowledge}), {where}", png, result.route)
        text += f"\nepisode {episode} drawn to {out / png.name}"
    if save_mjcf is not None:
        spec = specs[episode if episode is not None else 0]
        save_mjcf.write_text(scene_mjcf(spec_world(cfg, setup.embodiment, spec), setup.embodiment))
        text += f"\nworld of episode {spec.episode} written to {save_mjcf} (open it in MuJoCo's viewer)"
    return text


def _check_record(record: Path, out: Path, overwrite: bool, resume: bool) -> None:
    """Refuse a ``--record DIR`` inside ``--out`` (or holding it), a file, one in a missing
    directory, or one that holds files without ``--overwrite`` or ``--resume``; one line each."""
    inner, outer = record.resolve(), out.resolve()
    if inner == outer or inner.is_relative_to(outer) or outer.is_relative_to(inner):
        raise DepthnavError(f"--record {record} must lie outside --out {out} (and not hold it): --overwrite "
                            "replaces the run directory whole; choose another directory")
    if record.exists() and not record.is_dir():
        raise DepthnavError(f"--record {record} is a file; give a directory for the episodes' bags")
    if not record.exists():
        require_writable(record, "--record")
    held = record.is_dir() and any(record.iterdir())
    if held and not (overwrite or resume):
        raise DepthnavError(f"--record {record} already holds files; pass --overwrite to replace them (or --resume "
                            "to finish that run), or choose another directory")


def _record_target(record: Path, episode: int | None, overwrite: bool) -> RecordTarget:
    """Where ``--record DIR``'s bags are written: DIR itself when new, empty or resumed; with
    ``overwrite``, ``DIR.new`` beside a DIR that holds files, moved over it once the run is
    complete (as ``--out``)."""
    held = record.is_dir() and any(record.iterdir())
    work = aside(record) if held and overwrite else record
    if work != record:
        shutil.rmtree(work, ignore_errors=True)  # an earlier overwrite that never finished
    try:
        work.mkdir(exist_ok=True)
    except OSError as exc:
        raise DepthnavError(f"cannot create --record {work} ({exc.strerror}); choose another directory") from None
    return RecordTarget(work.resolve(), episode)  # absolute: the workers may start elsewhere


def run(config: Path | None, overrides: list[str], model_paths: list[Path], planners: str, out: Path,
        workers: int, ks: str | None, episode: int | None, force: bool, overwrite: bool,
        resume: bool = False, save_mjcf: Path | None = None, dask: str | None = None,
        record: Path | None = None) -> str:
    """`depthnav navigate`: resolve the models and their embodiment, run every episode (or, with
    ``resume``, those an interrupted run left), write the report; returns the text to print
    (notes and warnings go to stderr). With ``record``, every episode (with ``episode``, that
    one) is also written as a ROS 2 bag ``RECORD/episode_N/`` (:mod:`depthnav.navigate.record`)."""
    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    nav_overrides, embodiment_overrides = split_overrides(overrides)
    cfg = load_config(NavigateConfig, config, nav_overrides)
    check_world_name(cfg.world)
    _check_forest_flags(cfg, nav_overrides)
    if save_mjcf is not None:
        require_new_file(save_mjcf, "--save-mjcf", (".xml", ".mjcf"), ())
    setup, warned = resolve_models(model_paths, embodiment_overrides, force)
    check_planner_steps(cfg, setup.embodiment)
    k_list = _candidate_counts(ks, cfg.planner.learned.k, setup.embodiment.trajectory.n_angles)
    chosen, notes = resolve_planners(planners, setup.models)
    warned += _check_sweep(ks, k_list, planners, chosen)
    specs = episode_specs(cfg, chosen, k_list, n_world_episodes(cfg, setup.embodiment))
    if episode is not None and not 0 <= episode < len(specs):
        raise DepthnavError(f"--episode {episode} is out of range; this run has episodes 0..{len(specs) - 1}")
    gx, gy = cfg.forest.goal
    if cfg.world == "forest" and gx <= 0:
        warned.append(f"warning: forest.goal ({gx}, {gy}) lies behind the start (the robot faces +x): the planners "
                      "must first turn round, which the paper's forest never asks of them")
    for line in warned + notes:
        print(line, file=sys.stderr)
    if record is not None:
        _check_record(record, out, overwrite, resume)
    with OutputLock(out), OutputLock(record) if record is not None else nullcontext():
        replacing = overwrite and out.exists()
        recording = None if record is None else _record_target(record, episode, overwrite)
        try:
            said: list[str] = []
            rows, work = run_navigation(cfg, setup, chosen, out, workers, k_list, overwrite, resume=resume, dask=dask,
                                        recording=recording, finish=lambda rows, work: said.append(
                                            report.write_report(rows, work)
                                            + _extras(cfg, setup, specs, work, out, episode, save_mjcf)))
            text = said[0]
        except KeyboardInterrupt as exc:
            with interrupts_held():  # a second Ctrl-C must not cut this line short
                where = aside(out) if replacing else out
                old = f"; the old {out} is unchanged" if replacing else ""
                how = ("rerun with --overwrite to start the new run again" if replacing
                       else "rerun the same command with --resume to finish")
                raise Interrupted(f"finished episodes are kept in {where / results.PARTIAL}{old}; {how}",
                                  signal_name(exc)) from None
        replace_directory(work, out)
        if record is not None and recording is not None:
            replace_directory(recording.directory, record)
            text += f"\n{len(rows) if episode is None else 1} episode(s) recorded as ROS 2 bags in {record}"
    return text.replace(str(work), str(out))
