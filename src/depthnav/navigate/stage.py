"""`depthnav navigate`: the closed-loop benchmark of the learned planners against exhaustive
search, DWA and MPPI in the barrel forest, the Sector Worlds or a world file; written as CSV, a
summary table, PNGs and ``episodes.yaml`` (the worlds it drove, replayable with ``--world``)."""

from __future__ import annotations

import sys
from pathlib import Path

from depthnav.config import NavigateConfig, load_config
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.navigate import plots, report, results
from depthnav.navigate.models import ModelSetup, resolve_models, resolve_planners, split_overrides
from depthnav.navigate.runner import EpisodeRunner, run_navigation, scene_mjcf
from depthnav.navigate.specs import EpisodeSpec, episode_specs, n_world_episodes, spec_world
from depthnav.navigate.worlds import check_world_name
from depthnav.paths import OutputLock, aside, replace_directory, require_new_file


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


def run(config: Path | None, overrides: list[str], model_paths: list[Path], planners: str, out: Path,
        workers: int, ks: str | None, episode: int | None, force: bool, overwrite: bool,
        resume: bool = False, save_mjcf: Path | None = None, dask: str | None = None) -> str:
    """`depthnav navigate`: resolve the models and their embodiment, run every episode (or, with
    ``resume``, those an interrupted run left), write the report; returns the text to print
    (notes and warnings go to stderr)."""
    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    nav_overrides, embodiment_overrides = split_overrides(overrides)
    cfg = load_config(NavigateConfig, config, nav_overrides)
    check_world_name(cfg.world)
    if save_mjcf is not None:
        require_new_file(save_mjcf, "--save-mjcf", (".xml", ".mjcf"), ())
    setup, warned = resolve_models(model_paths, embodiment_overrides, force)
    k_list = _candidate_counts(ks, cfg.planner.learned.k, setup.embodiment.trajectory.n_angles)
    chosen, notes = resolve_planners(planners, setup.models)
    specs = episode_specs(cfg, chosen, k_list, n_world_episodes(cfg, setup.embodiment))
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
            text = report.write_report(rows, work) + _extras(cfg, setup, specs, work, out, episode, save_mjcf)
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
