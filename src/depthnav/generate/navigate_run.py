"""A navigate run directory as ``generate --from-run`` reads it: the embodiment its planners
used (``embodiment.yaml``), its renderer, seed and world (``config.yaml``), its planners and
model files (``run.yaml``) and the states it visited (``states.h5``, :mod:`depthnav.states`),
with one-line errors for anything that is not such a directory."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthnav.config import GenerateConfig, from_dict
from depthnav.errors import ConfigError, DepthnavError
from depthnav.generate.on_policy import RunSamples
from depthnav.paths import file_sha256
from depthnav.states import PARTS_DIR, STATES_FILE, RunStates, read_states

RUN_FILES = ("embodiment.yaml", "config.yaml", "run.yaml")
"""The settings files every navigate run directory holds."""
JITTER_MAX = (5.0, 5.0, 3.14159)
"""The largest jitter stds (x m, y m, heading rad): past them a jittered pose leaves the world
(and a huge one overflows to an infinite pose)."""
REMEDY = "give the --out directory of a `depthnav navigate` run"


@dataclass
class NavigateRun:
    """What a from-run file is made from."""

    path: Path
    embodiment: GenerateConfig
    """The robot, camera, trajectory and labels the run's planners and models used."""
    settings: dict[str, Any]
    """``config.yaml`` as read (the run's NavigateConfig): ``renderer``, ``seed``, ``world``, ..."""
    run: dict[str, Any]
    """``run.yaml`` as read: ``planners``, ``models``, ``model_sha256``, ``k_sweep``, ..."""
    states: RunStates
    states_sha256: str

    @property
    def seed(self) -> int:
        return int(self.settings.get("seed", 0))

    def identity(self) -> dict[str, Any]:
        """What the run is, for a from-run file's provenance: the directory, the states file's
        hash, the planners, model files and their hashes, the world and the seed."""
        keep = {k: v for k, v in self.run.items() if k in ("planners", "models", "model_sha256", "k_sweep",
                                                            "world_sha256")}
        return {"run": str(self.path.resolve()), "states_sha256": self.states_sha256, "run_seed": self.seed,
                "world": self.settings.get("world"), "run_renderer": self.settings.get("renderer"),
                "sensor_noise": self.settings.get("sensor_noise", "none"), "run_states": self.states.n_states,
                "run_episodes": len(self.states.episodes["episode"]), **keep}


def read_run(path: Path) -> NavigateRun:
    """The navigate run in directory ``path``, or a one-line DepthnavError saying why not."""
    path = Path(path)
    if not path.exists():
        raise DepthnavError(f"--from-run {path} does not exist; {REMEDY}")
    if not path.is_dir():
        raise DepthnavError(f"--from-run {path} is a file, not a navigate run directory; {REMEDY}")
    missing = [name for name in RUN_FILES if not (path / name).is_file()]
    if missing:
        raise DepthnavError(f"--from-run {path} is not a navigate run directory (no {missing[0]}); {REMEDY}")
    texts = {name: _mapping(path / name) for name in RUN_FILES}
    try:
        embodiment = from_dict(GenerateConfig, texts["embodiment.yaml"])
        embodiment.validate()
    except ConfigError as exc:
        raise DepthnavError(f"{path / 'embodiment.yaml'} is not a usable embodiment ({exc}); rerun the "
                            "navigate run with this depthnav") from None
    states_path = path / STATES_FILE
    if not states_path.is_file() and (path / PARTS_DIR).is_dir():
        raise DepthnavError(f"--from-run {path} is an unfinished navigate run (it holds {PARTS_DIR}/ but no "
                            f"{STATES_FILE}); finish it with `depthnav navigate --resume` and the same options")
    states = read_states(states_path)
    _check_same_run(path, states, texts["config.yaml"], texts["run.yaml"])
    return NavigateRun(path, embodiment, texts["config.yaml"], texts["run.yaml"], states, file_sha256(states_path))


def _check_same_run(path: Path, states: RunStates, settings: dict[str, Any], run: dict[str, Any]) -> None:
    """Refuse a states.h5 that another run recorded (copied in, or left by an older run): the
    seed, world, renderer, sensor noise and planners it names must be the directory's."""
    recorded = dict(states.provenance)
    if isinstance(recorded.get("run"), dict) and "planners" in recorded["run"]:
        recorded["planners"] = recorded["run"]["planners"]
    here = {**settings, "planners": run.get("planners")}
    for key in ("seed", "world", "renderer", "sensor_noise", "planners"):
        if key in recorded and recorded[key] != here.get(key):
            raise DepthnavError(f"--from-run {path}: its {STATES_FILE} was recorded by another run ({key} "
                                f"{recorded[key]!r}, this run's {here.get(key)!r}); rerun the navigate run "
                                "into this directory, or give the directory that recorded it")


def _mapping(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DepthnavError(f"{path} cannot be read ({str(exc).splitlines()[0][:80]}); rerun the navigate "
                            "run") from None
    if not isinstance(data, dict):
        raise DepthnavError(f"{path} is not a mapping of settings; rerun the navigate run")
    return data


def select_states(run: NavigateRun, every: int, jitter: tuple[float, float, float] | None) -> RunSamples:
    """Every ``every``-th recorded state of ``run``, in state order (states 0, every, 2 every, ...)."""
    if every < 1:
        raise DepthnavError(f"--every {every} must be at least 1 (1: every recorded state, N: every N-th)")
    states = run.states
    if states.n_states == 0:
        raise DepthnavError(f"--from-run {run.path} recorded no states (its episodes made no replanning); "
                            "nothing to generate")
    chosen = np.arange(0, states.n_states, every, dtype=np.int64)
    rows = states.episode_of(chosen).astype(np.int64)
    source = np.stack([states.episodes["episode"][rows].astype(np.int64), chosen], axis=1)
    return RunSamples(source, states.pose[chosen].astype(np.float64), states.velocity[chosen].astype(np.float64),
                      rows, states.solids.astype(np.float64), states.episodes["solid_offsets"].astype(np.int64),
                      jitter)


def parse_jitter(text: str | None) -> tuple[float, float, float] | None:
    """``X,Y,HEADING`` (stds in m, m, rad) as three floats, None for no jitter."""
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(np.isfinite(v) and 0 <= v <= top for v, top in zip(values, JITTER_MAX)):
        raise DepthnavError(f"--jitter {text!r} must be three non-negative numbers X,Y,HEADING (the stds of the "
                            f"pose jitter in m, m and rad, at most {','.join(f'{v:g}' for v in JITTER_MAX)}), "
                            "e.g. --jitter 0.05,0.05,0.05")
    return values  # type: ignore[return-value]
