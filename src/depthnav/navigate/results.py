"""The files of a navigation run directory: its settings and its episode rows.

``config.yaml`` (navigation), ``embodiment.yaml`` (robot, camera, trajectories from the models) and
``run.yaml`` (planners, k sweep, model files) and ``episodes.yaml`` (every world driven, in the
world-file format) say what the run is; ``episodes.csv.partial``
grows by one row per finished episode, in episode order, and becomes ``episodes.csv`` when the
run is complete. ``--resume`` reuses the complete rows of an interrupted run with the same
settings.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml
from depthnav.config.noise import PRESETS, noise_label
from depthnav.errors import DepthnavError
from depthnav.navigate.recovery import RECOVERY_BEHAVIOURS
from depthnav.paths import file_sha256
from depthnav.provenance import provenance
from depthnav.settings_files import FileRecord, file_records, refuse_changed

TIMING_COLUMNS = {
    "sensing_ms_per_replanning": ("render", "mapping"),
    "render_ms_per_replanning": ("render",),
    "mapping_ms_per_replanning": ("mapping",),
    "local_planning_ms_per_replanning": ("local",),
    "inference_ms_per_replanning": ("inference",),
    "generation_ms_per_replanning": ("generation",),
    "checking_ms_per_replanning": ("checking",),
    "fallback_ms_per_replanning": ("fallback",),
    "global_planning_ms_per_replanning": ("global",),
    "simulation_ms_per_replanning": ("simulation",),
}
"""Each timing column and the episode clocks it sums (:data:`depthnav.navigate.episode.TIMING_PARTS`),
as wall ms per replanning: sensing (render + mapping), local planning (the planner's call, of which
inference, generation and checking are parts and fallback the fallback stages' share), global
planning (the route) and simulation (stepping, bumper, goal and stuck tests)."""
GLOBAL_PLAN_FIELDS = ("global_replan_ms_p50", "global_replan_ms_p99")
"""Wall ms of one global replanning (A* and string pulling on the walls or the seen map), median
and 99th percentile over the episode's replannings (0 without any)."""
TIMING_FIELDS = (*TIMING_COLUMNS, *GLOBAL_PLAN_FIELDS, "warmup_s")
"""The columns that are wall times, so differ from run to run (everything else is reproducible)."""
RECOVERY_COUNTS = tuple(f"recoveries_{b}" for b in RECOVERY_BEHAVIOURS)
"""How often each recovery behaviour ran in the episode."""
RECOVERY_TIMES = tuple(f"recovery_{b}_s" for b in RECOVERY_BEHAVIOURS)
"""Simulated seconds the episode spent in each recovery behaviour."""
CSV_FIELDS = ("episode", "world", "planner", "knowledge", "density", "barrels", "scene", "scene_seed", "k", "outcome",
              "time_s", "path_length_m", "shortest_path_m", "spl", "collisions", "replannings", "global_replans",
              "trajectories_checked", "checked_per_replanning", *RECOVERY_COUNTS, *RECOVERY_TIMES, *TIMING_FIELDS,
              "inference_threads", "sensor_noise")
INT_FIELDS = ("episode", "barrels", "scene", "k", "collisions", "replannings", "global_replans", "trajectories_checked",
              *RECOVERY_COUNTS, "inference_threads")
FLOAT_FIELDS = ("time_s", "path_length_m", "shortest_path_m", "spl", "checked_per_replanning", *RECOVERY_TIMES,
                *TIMING_FIELDS)
PARTIAL, FINAL = "episodes.csv.partial", "episodes.csv"
EPISODES = "episodes.yaml"
"""The worlds the run drove, in the world-file format (``--world RUN/episodes.yaml`` replays them)."""


def settings(cfg: NavigateConfig, embodiment: GenerateConfig, planners: list[str], ks: list[int] | None,
             models: dict[str, Path]) -> dict[str, str]:
    """File name -> text of the files that define a run. ``run.yaml`` holds the sha256 of every
    settings file the run reads: each model file (``model_sha256``), a world file
    (``world_sha256``) and a sensor-noise file (``files``: ``sensor_noise``'s path and sha256,
    :mod:`depthnav.settings_files`); a key without a file is left out, so the ``run.yaml`` of a run
    without a noise file is what it always was."""
    run: dict[str, Any] = {"planners": planners, "k_sweep": ks,
                           "models": {h: str(p) for h, p in sorted(models.items())},
                           "model_sha256": {h: file_sha256(p) for h, p in sorted(models.items())}}
    if Path(cfg.world).is_file():  # a world file: its contents define the run too
        run["world_sha256"] = file_sha256(Path(cfg.world))
    noise = file_records({"sensor_noise": cfg.sensor_noise}, PRESETS)
    if noise:
        run["files"] = noise
    return {"config.yaml": dump_yaml(cfg), "embodiment.yaml": dump_yaml(embodiment),
            "run.yaml": yaml.safe_dump(run, sort_keys=True)}


def recorded_files(files: dict[str, str]) -> dict[str, FileRecord]:
    """Every settings file the defining ``files`` (:func:`settings`' texts) record, as
    :mod:`depthnav.settings_files` records one: ``model:HEAD``, ``world`` and ``sensor_noise``."""
    run, nav = yaml.safe_load(files["run.yaml"]) or {}, yaml.safe_load(files["config.yaml"]) or {}
    out = {f"model:{h}": {"path": str(p), "sha256": str(run.get("model_sha256", {}).get(h))}
           for h, p in run.get("models", {}).items()}
    if "world_sha256" in run:
        out["world"] = {"path": str(nav.get("world")), "sha256": str(run["world_sha256"])}
    return {**out, **run.get("files", {})}


def write_settings(work: Path, files: dict[str, str], forced: list[str], seed: int) -> None:
    """Write the defining files and ``provenance.json`` into a new run directory."""
    for name, text in files.items():
        (work / name).write_text(text)
    (work / "provenance.json").write_text(json.dumps(provenance(seed=seed, forced_embodiment_overrides=forced),
                                                     indent=2))


def resumable_rows(out: Path, files: dict[str, str]) -> list[dict[str, Any]]:
    """The finished rows of the interrupted run in ``out``, after checking it is the same run."""
    if (out / FINAL).is_file():
        raise DepthnavError(f"{out} holds a complete run; nothing to resume (pass --overwrite to run it again)")
    if not (out / PARTIAL).is_file():
        raise DepthnavError(f"nothing to resume: {out / PARTIAL} does not exist; run without --resume")
    for name, text in files.items():
        path = out / name
        if not path.is_file() or path.read_text() != text:
            if name == "run.yaml" and path.is_file():  # a model, world or noise file changed: name it
                refuse_changed(recorded_files({**files, name: path.read_text()}), recorded_files(files),
                               f"the interrupted run in {out}", "restore it, or pass --overwrite to start over")
            raise DepthnavError(f"{out} holds a run with other settings ({name} differs); rerun with that "
                                "run's options, or pass --overwrite to start over")
    return read_rows(out / PARTIAL)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The complete rows of an episode CSV, typed as :func:`row` makes them; reading stops at the
    first incomplete or malformed row (a run killed while writing it)."""
    rows: list[dict[str, Any]] = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None:  # empty: the run was killed before its header reached the disk
            return rows
        if tuple(reader.fieldnames or ()) != CSV_FIELDS:
            raise DepthnavError(f"{path} is not an episode table of this depthnav; pass --overwrite to start over")
        for raw in reader:
            try:
                if any(raw.get(k) in (None, "") for k in CSV_FIELDS) or int(raw["episode"]) != len(rows):
                    break
                rows.append({k: int(v) if k in INT_FIELDS else float(v) if k in FLOAT_FIELDS else v
                             for k, v in raw.items()})
            except ValueError:
                break
    return rows


def spl(succeeded: bool, shortest: float, taken: float) -> float:
    """Success weighted by path length (Anderson et al. 2018) of one episode: S l / max(p, l),
    with l the shortest path's length and p the path taken, metres."""
    if not succeeded or not shortest > 0:
        return 0.0
    return shortest / max(taken, shortest)


def row(cfg: NavigateConfig, spec: Any, r: Any) -> dict[str, Any]:
    """One CSV row of episode ``spec`` with result ``r``."""
    n = max(r.replannings, 1)
    return {"episode": spec.episode, "world": world_label(cfg), "planner": spec.planner, "knowledge": spec.knowledge,
            "density": spec.density, "barrels": spec.barrels, "scene": spec.scene,
            "scene_seed": f"{cfg.seed}/{spec.density}/{spec.barrels}/{spec.scene}",
            "k": spec.k, "outcome": r.outcome, "time_s": round(r.time, 2), "path_length_m": round(r.path_length, 3),
            "shortest_path_m": round(r.shortest, 3),
            "spl": round(spl(r.outcome == "SUCCEEDED", r.shortest, r.path_length), 4),
            "collisions": int(r.outcome == "COLLISION"), "replannings": r.replannings,
            "global_replans": r.global_replans, "trajectories_checked": r.trajectories_checked,
            "checked_per_replanning": round(r.trajectories_checked / n, 2),
            **{f"recoveries_{b}": r.recoveries[b] for b in RECOVERY_BEHAVIOURS},
            **{f"recovery_{b}_s": round(r.recovery_seconds[b], 2) for b in RECOVERY_BEHAVIOURS},
            **{column: round(1000 * sum(r.timings[part] for part in parts) / n, 3)
               for column, parts in TIMING_COLUMNS.items()},
            **_percentiles_ms(r.global_plan_seconds),
            "warmup_s": round(r.warmup_seconds, 3),
            "inference_threads": r.threads, "sensor_noise": noise_label(cfg.sensor_noise)}


def _percentiles_ms(seconds: list[float]) -> dict[str, float]:
    """The global replanning's p50 and p99 columns from its wall seconds."""
    if not seconds:
        return dict.fromkeys(GLOBAL_PLAN_FIELDS, 0.0)
    p50, p99 = np.percentile(1000 * np.asarray(seconds), [50, 99])
    return {"global_replan_ms_p50": round(float(p50), 3), "global_replan_ms_p99": round(float(p99), 3)}


def world_label(cfg: NavigateConfig) -> str:
    """The world's name in tables: forest, sector_sparse, sector_dense, or the world file's stem."""
    return cfg.world if cfg.world in ("forest", "sector_sparse", "sector_dense") else Path(cfg.world).stem
