"""`depthnav navigate`: the barrel-forest benchmark of learned informed sampling against
exhaustive search, run in parallel processes, written as CSV, a summary table and PNGs.

Every episode is determined by (seed, density, barrel count, scene index, planner, knowledge,
k), so results do not depend on the number of workers.
"""

from __future__ import annotations

import copy
import csv
import math
import multiprocessing as mp
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml
from tqdm import tqdm

from depthnav.config import NavigateConfig, dump_yaml, from_dict
from depthnav.errors import DepthnavError
from depthnav.navigate.episode import OUTCOMES, EpisodeResult, run_episode
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.planners import NEEDS_HEAD, PLANNERS, LocalPlanner
from depthnav.navigate.world import sample_forest, scene_rng
from depthnav.sensor import make_renderer

KNOWLEDGE = ("perception", "costmap")
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "min_range", "max_range")
CSV_FIELDS = ("episode", "planner", "knowledge", "density", "barrels", "scene", "scene_seed", "k", "outcome",
              "time_s", "path_length_m", "replannings", "trajectories_checked",
              "checked_per_replanning", "planning_ms_per_replanning", "inference_ms_per_replanning",
              "generation_ms_per_replanning", "checking_ms_per_replanning")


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


def scene_barrels(cfg: NavigateConfig, spec: EpisodeSpec) -> np.ndarray:
    return sample_forest(cfg.forest, cfg.robot, spec.barrels,
                         scene_rng(cfg.seed, spec.density, spec.barrels, spec.scene), spec.density == "dense")


class EpisodeRunner:
    """Per-process state: the renderer and the loaded model files."""

    def __init__(self, cfg: NavigateConfig, models: dict[str, Path]) -> None:
        from depthnav.deploy.predict import load_model

        self.cfg = cfg
        self.renderer = make_renderer("gl", cfg.robot, cfg.camera, max(cfg.barrels + [0]))
        self.models = {head: load_model(path) for head, path in models.items()}
        h, w = cfg.camera.height, cfg.camera.width
        for model in self.models.values():  # one-time kernel set-up is not planning time
            model.run(np.full((1, h, w), 2.0, np.float32))

    def run(self, spec: EpisodeSpec, record: bool = False) -> tuple[EpisodeSpec, EpisodeResult]:
        cfg = self.cfg
        if spec.k != cfg.planner.k:
            cfg = copy.deepcopy(cfg)
            cfg.planner.k = spec.k
        barrels = scene_barrels(cfg, spec)
        renderer = self._renderer_for(len(barrels))
        knowledge = make_knowledge("perception" if spec.knowledge == "none" else spec.knowledge, cfg.robot,
                                   cfg.camera, cfg.labels, cfg.forest, cfg.planner)
        model = self.models.get(NEEDS_HEAD.get(spec.planner, ""))
        planner = LocalPlanner(spec.planner, cfg, knowledge, model)
        return spec, run_episode(cfg, planner, renderer, barrels, record)

    def _renderer_for(self, n: int) -> Any:
        if n == max(self.cfg.barrels + [0]):
            return self.renderer
        return _PaddedRenderer(self.renderer, max(self.cfg.barrels + [0]))


class _PaddedRenderer:
    """Renders fewer barrels with the one model built for the most, parking the rest far away."""

    def __init__(self, renderer: Any, n: int) -> None:
        self.renderer, self.n = renderer, n

    def render(self, obstacles: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
        padded = np.tile([[1000.0, 1000.0, 0.2, 0.5]], (self.n, 1))
        padded[: len(obstacles)] = obstacles
        return self.renderer.render(padded, pose)


_RUNNER: EpisodeRunner | None = None


def _init(config_yaml: str, models: dict[str, str]) -> None:
    global _RUNNER
    warnings.simplefilter("ignore", FutureWarning)
    _RUNNER = EpisodeRunner(from_dict(NavigateConfig, yaml.safe_load(config_yaml)), {h: Path(p) for h, p in models.items()})


def _run(spec: EpisodeSpec) -> tuple[EpisodeSpec, EpisodeResult]:
    assert _RUNNER is not None
    return _RUNNER.run(spec)


def resolve_planners(names: str, models: dict[str, Any]) -> tuple[list[str], list[str]]:
    """The planners to run and one-line notes about the ones skipped for a missing model."""
    wanted = list(PLANNERS) if names == "all" else [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in PLANNERS]
    if unknown:
        raise DepthnavError(f"unknown planner {unknown[0]!r}; choose from {', '.join(PLANNERS)} or all")
    notes, keep = [], []
    for name in wanted:
        head = NEEDS_HEAD.get(name)
        if head is None or head in models:
            keep.append(name)
        elif names != "all":
            given = ", ".join(sorted(models)) or "none"
            raise DepthnavError(f"planner {name} needs a {head} model; the --model files given are "
                                f"{given}; export one with --head {head} and pass it with --model")
        else:
            notes.append(f"note: skipping planner {name}: no --model with head {head} was given")
    if not keep:
        raise DepthnavError("no planner left to run; pass --model files for the learned planners or "
                            "choose --planners exhaustive,dwa")
    return keep, notes


def check_models(cfg: NavigateConfig, paths: list[Path], force: bool) -> tuple[dict[str, Path], list[str]]:
    """Map each model file to its head, refusing duplicates and sensor mismatches (unless force)."""
    from depthnav.deploy.predict import load_model

    heads: dict[str, Path] = {}
    warnings_out: list[str] = []
    for path in paths:
        meta = load_model(path).meta
        head = meta["head"]
        if head == "regression":
            raise DepthnavError(f"{path} is a regression model; the planners use collision_free "
                                "(learned planners) and best_angle (naive) models")
        if head in heads:
            raise DepthnavError(f"two --model files have head {head} ({heads[head]} and {path}); give one per head")
        sensor = {k: float(getattr(cfg.camera, k)) for k in CAMERA_KEYS}
        theirs = {k: float(meta["camera"].get(k, math.nan)) for k in CAMERA_KEYS}
        diff = [k for k in CAMERA_KEYS if not math.isclose(sensor[k], theirs[k], rel_tol=1e-6)]
        if diff:
            message = (f"{path} was trained for another sensor ({', '.join(f'{k} {theirs[k]:g} vs {sensor[k]:g}' for k in diff)})")
            if not force:
                raise DepthnavError(message + "; pass --force to use it anyway")
            warnings_out.append("warning: " + message + "; used anyway (--force)")
        heads[head] = Path(path)
    return heads, warnings_out


def run_navigation(cfg: NavigateConfig, models: dict[str, Path], planners: list[str], out: Path,
                   workers: int = 1, ks: list[int] | None = None, overwrite: bool = False,
                   progress: bool = True) -> list[dict[str, Any]]:
    """Run every episode and write ``out/episodes.csv``; returns the rows."""
    cfg.validate()
    if workers < 1:
        raise DepthnavError(f"--workers must be at least 1; got {workers}")
    specs = episode_specs(cfg, planners, ks)
    for density in {s.density for s in specs}:  # fail before any work when barrels do not fit
        for b in cfg.barrels:
            scene_barrels(cfg, EpisodeSpec(0, "", "", density, b, 0, cfg.planner.k))
    if out.exists():
        if not overwrite:
            raise DepthnavError(f"output directory {out} already exists; pass --overwrite or choose another --out")
        shutil.rmtree(out)
    try:
        out.mkdir(parents=True)
    except OSError as exc:
        raise DepthnavError(f"cannot create {out} ({exc.strerror}); choose another --out") from None
    (out / "config.yaml").write_text(dump_yaml(cfg))
    results: Iterable[tuple[EpisodeSpec, EpisodeResult]]
    bar = tqdm(total=len(specs), unit="episode", desc="navigate", disable=not progress)
    rows = []
    if workers == 1:
        _init(dump_yaml(cfg), {h: str(p) for h, p in models.items()})
        results = map(_run, specs)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(workers, initializer=_init,
                                            initargs=(dump_yaml(cfg), {h: str(p) for h, p in models.items()}))
        results = pool.imap(_run, specs)
    # Rows are appended as episodes finish (in episode order) to a .partial file, renamed when
    # the run is complete: a killed run keeps what it finished and leaves nothing that looks done.
    partial = out / "episodes.csv.partial"
    try:
        with open(partial, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
            writer.writeheader()
            for spec, result in results:
                rows.append(_row(cfg, spec, result))
                writer.writerow(rows[-1])
                fh.flush()
                bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
    partial.replace(out / "episodes.csv")
    return rows


def _row(cfg: NavigateConfig, spec: EpisodeSpec, r: EpisodeResult) -> dict[str, Any]:
    n = max(r.replannings, 1)
    return {"episode": spec.episode, "planner": spec.planner, "knowledge": spec.knowledge, "density": spec.density,
            "barrels": spec.barrels, "scene": spec.scene, "scene_seed": f"{cfg.seed}/{spec.density}/{spec.barrels}/{spec.scene}",
            "k": spec.k, "outcome": r.outcome, "time_s": round(r.time, 2), "path_length_m": round(r.path_length, 3),
            "replannings": r.replannings, "trajectories_checked": r.trajectories_checked,
            "checked_per_replanning": round(r.trajectories_checked / n, 2),
            "planning_ms_per_replanning": round(1000 * r.planning_seconds / n, 3),
            "inference_ms_per_replanning": round(1000 * r.timings["inference"] / n, 3),
            "generation_ms_per_replanning": round(1000 * r.timings["generation"] / n, 3),
            "checking_ms_per_replanning": round(1000 * r.timings["checking"] / n, 3)}


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (planner, knowledge, density, k, barrels): success rate with its 95% CI,
    trajectories checked and planning time per replanning, outcome counts."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["planner"], row["knowledge"], row["density"], row["k"], row["barrels"]), []).append(row)
    out = []
    for (planner, knowledge, density, k, barrels), members in groups.items():
        n = len(members)
        wins = sum(m["outcome"] == "SUCCEEDED" for m in members)
        lo, hi = wilson(wins, n)
        out.append({"planner": planner, "knowledge": knowledge, "density": density, "k": k, "barrels": barrels,
                    "episodes": n, "success": wins / n, "ci_low": lo, "ci_high": hi,
                    "checked_per_replanning": float(np.mean([m["checked_per_replanning"] for m in members])),
                    "planning_ms": float(np.mean([m["planning_ms_per_replanning"] for m in members])),
                    **{o.lower(): sum(m["outcome"] == o for m in members) for o in OUTCOMES}})
    return out


def format_summary(summary: list[dict[str, Any]]) -> str:
    lines = [f"{'planner':<18}{'knowledge':<11}{'forest':<8}{'k':>3}{'barrels':>8}{'n':>5}"
             f"{'success':>9}{'95% CI':>15}{'checked':>9}{'plan ms':>9}  outcomes (S/C/St/T)"]
    for s in summary:
        ci = "[%.0f, %.0f]" % (100 * s["ci_low"], 100 * s["ci_high"])
        lines.append(f"{s['planner']:<18}{s['knowledge']:<11}{s['density']:<8}{s['k']:>3}{s['barrels']:>8}"
                     f"{s['episodes']:>5}{100 * s['success']:>8.0f}%{ci:>15}"
                     f"{s['checked_per_replanning']:>9.1f}{s['planning_ms']:>9.1f}  "
                     f"{s['succeeded']}/{s['collision']}/{s['stuck']}/{s['timed_out']}")
    return "\n".join(lines)
