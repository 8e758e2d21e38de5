"""`depthnav generate --from-run RUN`: the states a navigate run visited -> a dataset file
(schema version 2, ``data/README.md``): on-policy data for training again (DAgger).

Sample i is the i-th selected state (every ``--every``-th of ``RUN/states.h5``, in state
order), made by :mod:`depthnav.generate.on_policy`. The file's robot, camera, trajectory and
labels are the run's (``embodiment.yaml``), its renderer the run's unless ``--renderer`` says
otherwise. Its seed is by default derived from the run (:func:`derived_seed`), so files made
from two runs never share (seed, split) and ``depthnav train`` takes one as the other's
held-out set. Blocks, resumption and assembly are those of :mod:`depthnav.generate.stage`; the
run's identity (the states file's hash, ``--every``, ``--jitter``) and the noise file's hash are
part of the manifest, so a changed run or noise file is refused on resume.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from depthnav.config import EMBODIMENT_SECTIONS, GenerateConfig, from_dict, to_dict
from depthnav.config.loader import merge_overrides, parse_override
from depthnav.config.noise import resolve_noise
from depthnav.dataset import FROM_RUN_VERSION, FromRunFile, config_yaml
from depthnav.engines import Task, check_worker_count, open_engine
from depthnav.errors import ConfigError, DepthnavError
from depthnav.generate.navigate_run import NavigateRun, parse_jitter, read_run, select_states
from depthnav.generate.on_policy import FromRunGenerator, RunSamples, from_run_worker
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import BlockWorker, GenerateResult, _fill, _manifest, _prepare, interruptible
from depthnav.paths import OutputLock
from depthnav.sensor import make_renderer
from depthnav.states import STATES_FILE
from depthnav.trajectory import trajectory_poses

SETTABLE = ("seed", "split", "renderer", "noise", "block_size", "compression_level")
"""The config keys a from-run file may set; the rest is the run's (embodiment) or its own."""


def derived_seed(run: NavigateRun) -> int:
    """The default seed of a file made from ``run``: 31 bits of sha256("RUN_SEED:STATES_SHA256"),
    distinct for two runs (two states files) even when both ran with the same seed."""
    digest = hashlib.sha256(f"{run.seed}:{run.states_sha256}".encode()).hexdigest()
    return int(digest[:8], 16) >> 1


def mixed_objects(samples: RunSamples) -> int:
    """Objects of the mixed model that holds every selected world (5 box and 1 cylinder slots
    each): what the gl and raycast renderers are built with."""
    _, boxes, cylinders = samples.counts()
    return max(1, math.ceil(boxes / 5), cylinders)


def from_run_config(run: NavigateRun, samples: RunSamples, overrides: list[str]) -> GenerateConfig:
    """The stored config: the run's embodiment, the mixed family (``max_objects``: enough slots
    for every selected world, at most SceneConfig.MAX_OBJECTS), one sample per selected state,
    the run's renderer, the derived seed, split train; then ``overrides`` of :data:`SETTABLE`."""
    for text in overrides:
        key = ".".join(parse_override(text)[0])
        if key not in SETTABLE:
            raise ConfigError(f"--set {key}: a from-run file keeps the run's robot, camera, trajectory and labels "
                              f"and one sample per selected state; only {', '.join(SETTABLE)} can be set")
    base = to_dict(run.embodiment)
    cap = GenerateConfig().scene.MAX_OBJECTS
    data: dict[str, Any] = {section: base[section] for section in EMBODIMENT_SECTIONS}
    data.update(samples=len(samples.source), seed=derived_seed(run), split="train",
                renderer=run.settings.get("renderer", "analytic"),
                scene={"family": "mixed", "max_objects": min(mixed_objects(samples), cap)})
    cfg = from_dict(GenerateConfig, merge_overrides(data, overrides))
    cfg.validate()
    resolve_noise(cfg.noise, "noise")
    if cfg.renderer != "analytic" and mixed_objects(samples) > cap:
        print(f"warning: a selected world has more solids than scene.max_objects={cap} holds; the file's "
              f"config cannot rebuild its {cfg.renderer} model (the analytic renderer can)", file=sys.stderr)
    return cfg


def _identity(run: NavigateRun, every: int, jitter: tuple[float, float, float] | None) -> dict[str, Any]:
    return {"states_sha256": run.states_sha256, "every": every, "jitter": None if jitter is None else list(jitter)}


def _refuse_other_run(out: Path, identity: dict[str, Any], overwrite: bool) -> None:
    """A partial run of ``out`` made from another run's states says so (before the general
    'different config' line of the stage)."""
    partial = PartialRun(partial_dir(out))
    if overwrite or not partial.exists:
        return
    before = partial.manifest().get("from_run")
    if before is not None and before.get("states_sha256") != identity["states_sha256"]:
        raise DepthnavError(f"{partial.root} holds an interrupted run made from another navigate run (its "
                            f"states.h5 had sha256 {str(before.get('states_sha256'))[:12]}..., this one "
                            f"{identity['states_sha256'][:12]}...); rerun with that run, or pass --overwrite")


@dataclass
class FromRunPlan:
    """Everything a from-run file is made from, decided before any work."""

    cfg: GenerateConfig
    samples: RunSamples
    mixed_objects: int
    """Slots of the gl and raycast model (:func:`mixed_objects`)."""
    identity: dict[str, Any]
    """The run's identity in the manifest: states hash, --every, --jitter."""
    schema: FromRunFile
    manifest: dict[str, Any]


def plan_from_run(run_dir: Path, every: int = 1, jitter: str | None = None,
                  overrides: list[str] | None = None) -> FromRunPlan:
    """Read and check the run and the options; the file's config, samples and manifest."""
    steps = parse_jitter(jitter)
    run = read_run(run_dir)
    samples = select_states(run, every, steps)
    cfg = from_run_config(run, samples, list(overrides or []))
    identity = _identity(run, every, steps)
    schema = FromRunFile(max(samples.counts()[0], 1),
                         json.dumps({**run.identity(), **identity, "selected": cfg.samples}, sort_keys=True))
    manifest = _manifest(cfg, FROM_RUN_VERSION, from_run=identity)  # with the noise file's hash
    return FromRunPlan(cfg, samples, mixed_objects(samples), identity, schema, manifest)


def generate_from_run(run_dir: Path, out: Path, every: int = 1, jitter: str | None = None,
                      overrides: list[str] | None = None, workers: int = 1, resume: bool = False,
                      overwrite: bool = False, progress: bool = True) -> GenerateResult:
    """Write the from-run file of ``run_dir``'s states into ``out`` (see the module docstring)."""
    check_worker_count(workers)
    out = Path(out)
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise DepthnavError(f"--out {out} should end in .h5 (an HDF5 dataset file)")
    plan = plan_from_run(run_dir, every, jitter, overrides)
    if out.resolve() == (Path(run_dir) / STATES_FILE).resolve():
        raise DepthnavError(f"--out {out} is the run's own {STATES_FILE}, which this command reads; choose "
                            "another path")
    cfg = plan.cfg
    local = FromRunGenerator(cfg, plan.samples, plan.mixed_objects) if workers == 1 else None  # probes the renderer
    if local is None and cfg.renderer == "gl":
        make_renderer("gl", cfg.robot, cfg.camera, 0, mixed_objects=1).close()
    poses = trajectory_poses(cfg.trajectory, cfg.robot)  # the family at rest the file stores
    with open_engine(workers, None) as engine, OutputLock(out):
        _refuse_other_run(out, plan.identity, overwrite)
        partial = _prepare(cfg, out, resume, overwrite, plan.manifest)
        payload = (config_yaml(cfg), str(partial.root), plan.samples, plan.mixed_objects)
        task = Task(from_run_worker, payload, local=BlockWorker(local, partial) if local is not None else None)
        return interruptible(lambda: _fill(cfg, out, partial, engine, task, poses, progress, None, plan.schema),
                             cfg, out, partial, engine, None)


def run(run_dir: Path, overrides: list[str], out: Path, workers: int, resume: bool, overwrite: bool,
        every: int | None, jitter: str | None, conflicts: dict[str, object] | None = None) -> str:
    """`depthnav generate --from-run`: refuse the options that contradict it (``conflicts``:
    option -> its value, None when not given), generate, and return the lines to print."""
    given = [name for name, value in (conflicts or {}).items() if value is not None]
    if given:
        raise DepthnavError(f"{given[0]} contradicts --from-run: a from-run file is one file with one sample per "
                            "selected state (choose them with --every) and the run's robot, camera, trajectory "
                            f"and labels; drop {given[0]}")
    result = generate_from_run(run_dir, out, 1 if every is None else every, jitter, overrides, workers, resume,
                               overwrite, progress=True)
    rate = result.samples / max(result.seconds, 1e-9)
    return (f"wrote {result.samples} samples from the states of {run_dir} to {result.out} in {result.seconds:.1f} s "
            f"({rate:.0f} samples/s; {result.blocks_reused} blocks reused from an interrupted run)\n"
            f"summary: depthnav inspect {result.out}")
