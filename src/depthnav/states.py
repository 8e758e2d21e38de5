"""The states a navigate run visited (``RUN/states.h5``): per replanning the robot's world pose,
speed and turn rate, and per episode the world's solids, so that ``depthnav generate --from-run``
can render and label exactly what the robot faced (on-policy data, DAgger).

While a run goes, each finished episode's states are one ``.npz`` in ``RUN/states.parts/``
(written before the episode's CSV row, each renamed into place), so a killed run keeps them and
``--resume`` goes on; the complete run assembles them into ``states.h5`` and drops the parts.

File layout (schema ``depthnav.states``, version 1); E episodes, R states, M solids in all:

- ``episodes/{episode, barrels, scene}`` (E,) int64; ``episodes/{planner, knowledge, world,
  density, outcome}`` (E,) str; ``episodes/state_offsets`` (E + 1,) int64 (episode e's states
  are rows offsets[e]:offsets[e+1]); ``episodes/solid_offsets`` (E + 1,) int64 likewise into
  ``solids``; ``episodes/goal`` (E, 2) float64, metres.
- ``solids`` (M, 8) float64: every solid the robot could hit (objects and walls), world frame,
  the columns of :data:`depthnav.objects.SOLID_COLUMNS`.
- ``states/time`` (R,) s; ``states/pose`` (R, 3) (x, y, heading) world frame, m and rad, where
  the image of that replanning was taken; ``states/velocity`` (R, 2) (v m/s, w rad/s) the plan
  started from.
- root attributes: ``schema``, ``schema_version``, ``n_episodes``, ``n_states``, ``provenance``
  (JSON) and ``complete`` (written last).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from depthnav.errors import DepthnavError
from depthnav.objects.solids import SOLID_COLUMNS

SCHEMA = "depthnav.states"
SCHEMA_VERSION = 1
STATES_FILE = "states.h5"
PARTS_DIR = "states.parts"
TEXT_FIELDS = ("planner", "knowledge", "world", "density", "outcome")
INT_FIELDS = ("episode", "barrels", "scene")
STATE_COLUMNS = ("time", "x", "y", "heading", "v", "w")
"""The columns of one episode's (R, 6) state rows."""


@dataclass
class EpisodeStates:
    """One episode's visited states and its world."""

    episode: int
    planner: str
    knowledge: str
    world: str
    density: str
    barrels: int
    scene: int
    outcome: str
    goal: np.ndarray
    """(2,) the goal, metres, world frame."""
    solids: np.ndarray
    """(m, 8) the world's solids (objects and walls), world frame."""
    states: np.ndarray
    """(R, 6) per replanning (time s, x m, y m, heading rad, v m/s, w rad/s)."""


def part_path(parts: Path, episode: int) -> Path:
    return parts / f"episode_{episode:06d}.npz"


def write_part(run_dir: Path, states: EpisodeStates) -> None:
    """Write one finished episode's states into ``RUN/states.parts/`` (atomically)."""
    parts = run_dir / PARTS_DIR
    parts.mkdir(exist_ok=True)
    final = part_path(parts, states.episode)
    tmp = final.with_name(final.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **{k: np.asarray(getattr(states, k)) for k in (*TEXT_FIELDS, *INT_FIELDS)},
                 goal=np.asarray(states.goal, float), solids=np.asarray(states.solids, float),
                 states=np.asarray(states.states, float).reshape(-1, len(STATE_COLUMNS)))
    os.replace(tmp, final)


def read_part(path: Path) -> EpisodeStates:
    with np.load(path) as z:
        return EpisodeStates(**{k: str(z[k]) for k in TEXT_FIELDS}, **{k: int(z[k]) for k in INT_FIELDS},
                             goal=z["goal"], solids=z["solids"], states=z["states"])


def missing_parts(run_dir: Path, n_episodes: int) -> list[int]:
    """The episodes among the first ``n_episodes`` whose states part is missing."""
    parts = run_dir / PARTS_DIR
    return [e for e in range(n_episodes) if not part_path(parts, e).is_file()]


def assemble(run_dir: Path, n_episodes: int, provenance: dict[str, Any]) -> Path:
    """Gather the parts of episodes 0..n_episodes-1 into ``RUN/states.h5`` (written beside, then
    renamed into place) and remove the parts directory; returns the file."""
    parts = [read_part(part_path(run_dir / PARTS_DIR, e)) for e in range(n_episodes)]
    out = run_dir / STATES_FILE
    tmp = out.with_name(out.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["schema"], f.attrs["schema_version"] = SCHEMA, SCHEMA_VERSION
        f.attrs["n_episodes"] = n_episodes
        f.attrs["n_states"] = sum(len(p.states) for p in parts)
        f.attrs["provenance"] = json.dumps(provenance, sort_keys=True)
        episodes = f.create_group("episodes")
        for key in TEXT_FIELDS:
            episodes.create_dataset(key, data=[getattr(p, key) for p in parts], dtype=h5py.string_dtype())
        for key in INT_FIELDS:
            episodes.create_dataset(key, data=np.array([getattr(p, key) for p in parts], np.int64))
        episodes["goal"] = np.array([p.goal for p in parts], float).reshape(-1, 2)
        episodes["state_offsets"] = np.cumsum([0] + [len(p.states) for p in parts]).astype(np.int64)
        episodes["solid_offsets"] = np.cumsum([0] + [len(p.solids) for p in parts]).astype(np.int64)
        f["solids"] = _rows([p.solids for p in parts], 8)
        rows = _rows([p.states for p in parts], len(STATE_COLUMNS))
        f["states/time"] = rows[:, 0]
        f["states/pose"] = rows[:, 1:4]
        f["states/velocity"] = rows[:, 4:6]
        f.attrs["complete"] = True
    os.replace(tmp, out)
    shutil.rmtree(run_dir / PARTS_DIR, ignore_errors=True)
    return out


def _rows(arrays: list[np.ndarray], width: int) -> np.ndarray:
    return np.concatenate(arrays).reshape(-1, width) if arrays else np.zeros((0, width))


@dataclass
class RunStates:
    """A run's ``states.h5``, read whole (it is small: 48 bytes a state)."""

    path: Path
    episodes: dict[str, np.ndarray]
    """Per-episode columns (E,) (:data:`TEXT_FIELDS`, :data:`INT_FIELDS`, ``goal`` (E, 2)) and
    the (E + 1,) ``state_offsets`` and ``solid_offsets``."""
    solids: np.ndarray
    """(M, 8) every episode's solids, world frame."""
    time: np.ndarray
    """(R,) seconds."""
    pose: np.ndarray
    """(R, 3) world poses."""
    velocity: np.ndarray
    """(R, 2) (v, w)."""
    provenance: dict[str, Any]

    @property
    def n_states(self) -> int:
        return len(self.time)

    def episode_of(self, state: np.ndarray) -> np.ndarray:
        """(k,) the episode index of each state index in ``state`` (k,)."""
        return np.searchsorted(self.episodes["state_offsets"], state, side="right") - 1

    def world_solids(self, episode: int) -> np.ndarray:
        """(m, 8) the solids of ``episode``'s world, world frame."""
        a, b = self.episodes["solid_offsets"][episode:episode + 2]
        return self.solids[a:b]


def read_states(path: Path) -> RunStates:
    """Read and check a ``states.h5``; one-line errors for a missing, foreign or damaged file."""
    path = Path(path)
    if path.is_dir():
        raise DepthnavError(f"{path} is a directory, not a states file; rerun the navigate run")
    if not path.is_file():
        raise DepthnavError(f"{path} does not exist: the run recorded no states; rerun it with this "
                            "depthnav's `depthnav navigate` (record_states: true, the default)")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("schema") != SCHEMA or not f.attrs.get("complete", False):
                raise DepthnavError(f"{path} is not a complete depthnav states file; rerun the navigate run")
            if int(f.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
                raise DepthnavError(f"{path} has states schema version {f.attrs.get('schema_version')}, this "
                                    f"depthnav reads {SCHEMA_VERSION}; rerun the navigate run")
            episodes = {k: f["episodes"][k][:] for k in (*INT_FIELDS, "goal", "state_offsets", "solid_offsets")}
            episodes.update({k: np.array([_text(v) for v in f["episodes"][k][:]]) for k in TEXT_FIELDS})
            states = RunStates(path, episodes, f["solids"][:], f["states/time"][:], f["states/pose"][:],
                               f["states/velocity"][:], json.loads(f.attrs["provenance"]))
    except (OSError, KeyError, ValueError) as exc:
        raise DepthnavError(f"{path} is damaged ({str(exc).splitlines()[0][:80]}); rerun the navigate run") from None
    _check(states)
    return states


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _check(states: RunStates) -> None:
    """Refuse a file whose arrays do not fit together (shapes, offsets) or hold non-finite values."""
    problem = _shape_problem(states) or _offset_problem(states)
    if problem is None and not all(np.isfinite(a).all() for a in (states.pose, states.velocity, states.solids)):
        problem = "its poses, velocities or solids are not finite"
    if problem is not None:
        raise DepthnavError(f"{states.path} is damaged ({problem}); rerun the navigate run")


def _shape_problem(states: RunStates) -> str | None:
    n_states, n_episodes = states.n_states, len(states.episodes["episode"])
    expected = {"states/pose": (states.pose, (n_states, 3)), "states/velocity": (states.velocity, (n_states, 2)),
                "solids": (states.solids, (len(states.solids), len(SOLID_COLUMNS))),
                "episodes/goal": (states.episodes["goal"], (n_episodes, 2)),
                "states/time": (states.time, (n_states,))}
    expected.update({f"episodes/{k}": (states.episodes[k], (n_episodes,)) for k in (*TEXT_FIELDS, *INT_FIELDS)})
    for name, (array, shape) in expected.items():
        if array.shape != shape:
            return f"{name} has shape {array.shape}, not {shape}"
    return None


def _offset_problem(states: RunStates) -> str | None:
    n_episodes = len(states.episodes["episode"])
    for key, total, what in (("state_offsets", states.n_states, "states"), ("solid_offsets", len(states.solids),
                                                                            "solids")):
        offsets = states.episodes[key]
        if (offsets.shape != (n_episodes + 1,) or offsets[0] != 0 or offsets[-1] != total
                or (np.diff(offsets) < 0).any()):
            return f"its {key.replace('_', ' ')} do not match its {what}"
    return None
