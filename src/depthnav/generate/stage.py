"""`depthnav generate`: scenes -> depth images -> departure-angle labels -> one HDF5 file.

Work is split into fixed blocks of ``block_size`` samples. Sample i's random generator is spawned
from (seed, split, i) alone, block statistics are merged in block order, and blocks are written
in order, so the file is the same whatever the number of worker processes, and a resumed run
gives the same file as an uninterrupted one.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NoReturn, Protocol

import numpy as np
import yaml
from tqdm import tqdm

from depthnav.backdrop import cans_as_solids, sample_walls, with_backdrop
from depthnav.collision import PerceptionChecker, WorldChecker, checked_radius
from depthnav.config import GenerateConfig, dump_yaml, from_dict, load_config
from depthnav.config.noise import PRESETS, resolve_noise
from depthnav.dataset import (BACKDROP, OBJECT_INDEX, OBSTACLES, SCHEMA_VERSION, SOLIDS, FromRunFile, config_yaml,
                              open_dataset, pad_solids, per_sample_keys)
from depthnav.errors import DepthnavError, Interrupted, interrupt_behind, interrupts_held, signal_name
from depthnav.engines import DaskEngine, Engine, Probe, Task, check_worker_count, config_digest, open_engine
from depthnav.generate.blocks import STAGES, make_block
from depthnav.generate.assemble import Assembler, VirtualAssembler, n_blocks, run_provenance, trajectory_family
from depthnav.generate.partial import MANIFEST, BlocksLeft, PartialRun, partial_dir
from depthnav.generate.shards import DASK_SHARD_BLOCKS, ShardLayout, ShardsLeft, shard_dir, shard_worker
from depthnav.objects import SolidChecker
from depthnav.paths import OutputLock, prepare_output
from depthnav.scene import sample_obstacles, sample_solids
from depthnav.sensor import scene_renderer
from depthnav.settings_files import FileRecord, file_records, refuse_changed
from depthnav.noise import SensorNoise
from depthnav import rng as streams
from depthnav.trajectory import departure_angles, trajectory_poses



def sample_rng(cfg: GenerateConfig, index: int) -> np.random.Generator:
    """The generator of sample ``index``: depends on (seed, split, index) only."""
    return streams.generator(f"scene/{cfg.split}", cfg.seed, index)


def sample_scene(cfg: GenerateConfig, index: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Sample ``index``'s scene: what the renderer and the world checker take ((n, 4) cans, or
    (m, 8) solids for a mixed scene or one with backdrop walls: the objects', then the walls'),
    and its per-sample scene arrays as stored. The walls come from their own stream
    (``generate/backdrop``), so the objects are the same with them and without."""
    rng = sample_rng(cfg, index)
    if cfg.scene.family == "mixed":
        scene, owner = sample_solids(cfg.scene, cfg.robot, rng)
        padded, padded_owner = pad_solids(scene, owner, cfg.scene.solid_slots)
        stored = {SOLIDS: padded, OBJECT_INDEX: padded_owner}
    else:
        scene = sample_obstacles(cfg.scene, cfg.robot, rng)
        stored = {OBSTACLES: scene}
    if not cfg.scene.has_backdrop:
        return scene, stored
    objects = scene if cfg.scene.family == "mixed" else cans_as_solids(scene)
    walls_rng = streams.generator("generate/backdrop", cfg.seed, streams.STREAMS[f"scene/{cfg.split}"].tag, index)
    stored[BACKDROP] = sample_walls(cfg.scene, cfg.robot, objects, walls_rng)
    return with_backdrop(objects, stored[BACKDROP]), stored


class SampleGenerator:
    """Everything one process needs to turn sample indices into labelled depth images."""

    def __init__(self, cfg: GenerateConfig, poses: np.ndarray | None = None) -> None:
        """Args:
            poses: (n_angles, n_poses, 3) the trajectory family, if already integrated.
        """
        self.cfg = cfg
        self.renderer = scene_renderer(cfg.renderer, cfg.robot, cfg.camera, cfg.scene)
        self.angles = departure_angles(cfg.trajectory)
        self.poses = trajectory_poses(cfg.trajectory, cfg.robot) if poses is None else poses
        self.perception = PerceptionChecker(self.poses, cfg.robot, cfg.camera, cfg.labels, precompute=True)
        self.world: WorldChecker | SolidChecker = (
            SolidChecker(checked_radius(cfg.robot), cfg.robot.floor_tolerance, cfg.robot.height)
            if cfg.scene.family == "mixed" or cfg.scene.has_backdrop else WorldChecker(cfg.robot))
        noise = resolve_noise(cfg.noise, "noise")
        self.noise = SensorNoise(noise, cfg.camera, "generate/noise", cfg.seed) if noise.active else None
        self.timings = dict.fromkeys(STAGES, 0.0)

    def block(self, block: int) -> dict[str, np.ndarray]:
        """The arrays of one block: encoded depth chunks, per-sample arrays and block stats."""
        keys = per_sample_keys(self.cfg.scene.family, backdrop=self.cfg.scene.has_backdrop)
        return make_block(self, block, keys, self.scene, lambda poses: self.perception)

    def scene(self, index: int) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(what the renderer and world checker take, the trajectories (A, P, 3), the stored
        scene arrays) of sample ``index``: every sample shares the at-rest family."""
        obstacles, stored = sample_scene(self.cfg, index)
        return obstacles, self.poses, stored


@dataclass
class GenerateResult:
    """What a generate run did."""

    out: Path
    samples: int
    seconds: float
    blocks_reused: int
    timings: dict[str, float] = field(default_factory=dict)
    """Seconds per stage summed over every worker, plus 'assemble' in the main process."""


class BlockMaker(Protocol):
    """What makes a run's blocks: :class:`SampleGenerator`, or a from-run file's generator."""

    timings: dict[str, float]

    def block(self, block: int) -> dict[str, np.ndarray]: ...


class BlockWorker:
    """One process's worker: makes a block and writes it as a part file of the partial run."""

    def __init__(self, generator: BlockMaker, partial: PartialRun) -> None:
        self.generator, self.partial = generator, partial

    def __call__(self, block: int) -> tuple[int, int, dict[str, float]]:
        """(block, samples, seconds by stage) of block ``block``, written."""
        generator = self.generator
        before = dict(generator.timings)
        arrays = generator.block(block)
        self.partial.write_block(block, arrays)
        return block, len(arrays["depth_offsets"]) - 1, {k: generator.timings[k] - before[k] for k in STAGES}


def block_worker(config_yaml: str, root: str, poses: np.ndarray) -> BlockWorker:
    """The task factory every engine's worker calls once: its renderer, checkers and part writer.
    A worker started after a settings file of the run changed (a dask worker that joins late)
    refuses in one line rather than add blocks made with the edited file."""
    cfg = from_dict(GenerateConfig, yaml.safe_load(config_yaml))
    partial = PartialRun(Path(root))
    generator = SampleGenerator(cfg, poses)
    refuse_changed(partial.manifest().get("files"), settings_files(cfg), f"the run in {partial.root} started",
                   "restore it and rerun with --resume, or pass --overwrite to start over")
    return BlockWorker(generator, partial)


def settings_files(cfg: GenerateConfig) -> dict[str, FileRecord]:
    """The settings files a generate run reads (the noise YAML; a preset is none), with each
    one's sha256 (:mod:`depthnav.settings_files`); the ``--config`` file is in the config itself."""
    return file_records({"noise": cfg.noise}, PRESETS)


def _manifest(cfg: GenerateConfig, schema_version: int = SCHEMA_VERSION, **extra: object) -> dict[str, object]:
    """What identifies a run's parts: the schema, the resolved config, ``extra`` (a from-run
    file's run) and, when it reads any, its settings files' hashes (``files``; left out without
    one, so a clean run's manifest, and its shard names, are what they always were)."""
    files = settings_files(cfg)
    return {"schema_version": schema_version, "config": config_yaml(cfg), **extra, **({"files": files} if files else {})}


def _same_run(partial: PartialRun, manifest: dict[str, object]) -> bool:
    """Whether ``partial`` holds the run ``manifest`` describes; a one-line DepthnavError naming
    the settings file when that file's contents are all that changed since it was started."""
    stored, now = partial.manifest(), dict(manifest)
    if stored == now:
        return True
    if {k: v for k, v in stored.items() if k != "files"} == {k: v for k, v in now.items() if k != "files"}:
        refuse_changed(stored.get("files"), now.get("files") or {}, f"the interrupted run in {partial.root}",
                       "restore it, or pass --overwrite to start over")
    return False


def _prepare(cfg: GenerateConfig, out: Path, resume: bool, overwrite: bool,
             manifest: dict[str, object] | None = None) -> PartialRun:
    """Decide what to do with an existing output or partial run; return the partial run to fill
    (``manifest``: what identifies the run, :func:`_manifest` unless given).

    An existing ``out`` is only replaced at the very end (the assembled file is renamed over it),
    so an interrupted ``--overwrite`` keeps the old file."""
    manifest = _manifest(cfg) if manifest is None else manifest
    partial = PartialRun(partial_dir(out))
    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    if resume and out.is_file():
        if partial.exists and _same_run(partial, manifest):
            return partial  # an interrupted --overwrite: finish it, then replace the old file
        open_dataset(out).close()  # a foreign or damaged file fails here with its reason
        raise DepthnavError(f"{out} is already complete; nothing to resume "
                            "(pass --overwrite to regenerate it)")
    prepare_output(out, overwrite=overwrite)
    if partial.exists:
        if overwrite:
            partial.remove()
        elif not _same_run(partial, manifest):
            raise DepthnavError(f"{partial.root} holds an interrupted run with a different config, "
                                "seed or sample count; rerun with its settings, or pass "
                                "--overwrite to start over")
        else:
            return partial
    elif resume:
        raise DepthnavError(f"nothing to resume for {out} (no {partial.root}); run without --resume")
    partial.create(manifest)
    return partial


def _check_labels(cfg: GenerateConfig, poses: np.ndarray) -> None:
    """Warn when no trajectory reaches the collision-free threshold (every such label would be
    'blocked') and when the angle grid has no straight-ahead angle."""
    reach = float(np.hypot(poses[:, -1, 0], poses[:, -1, 1]).max())
    threshold = cfg.labels.collision_free_threshold
    if threshold > reach:  # the distances stay meaningful; only the collision-free labels are void
        print(f"warning: labels.collision_free_threshold ({threshold} m) is beyond the trajectories' reach "
              f"({reach:.2f} m): every collision-free label will be 'blocked'; lower it, or raise "
              "trajectory.speed or trajectory.horizon", file=sys.stderr)
    if cfg.trajectory.n_angles % 2 == 0 and cfg.trajectory.max_angle > 0:
        print(f"warning: trajectory.n_angles={cfg.trajectory.n_angles} is even, so no angle points straight "
              "ahead (the paper's 51 does)", file=sys.stderr)
    if cfg.trajectory.speed > cfg.robot.max_speed:
        print(f"warning: trajectory.speed ({cfg.trajectory.speed} m/s) exceeds robot.max_speed "
              f"({cfg.robot.max_speed} m/s): the robot saturates and lags its desired point", file=sys.stderr)
    half_fov = math.atan(max(cfg.camera.cx, cfg.camera.width - 1 - cfg.camera.cx) / cfg.camera.fx)
    if cfg.trajectory.max_angle > half_fov:
        print(f"warning: trajectory.max_angle ({cfg.trajectory.max_angle:.3f} rad) is beyond the camera's half "
              f"field of view ({half_fov:.3f} rad): the outer trajectories leave the image, where PiPS sees "
              "them free", file=sys.stderr)


def _check_scenes_feasible(cfg: GenerateConfig) -> None:
    """Fail before any work when the cans (or objects) cannot be placed (a few scenes are drawn
    as a probe)."""
    for index in range(min(cfg.samples, 8)):
        sample_scene(cfg, index)


def generate(cfg: GenerateConfig, out: Path, workers: int = 1, resume: bool = False,
             overwrite: bool = False, progress: bool = True, shard_size: int = 0,
             dask: str | None = None) -> GenerateResult:
    """Generate the dataset ``cfg`` describes into ``out`` (see the module docstring). With
    ``shard_size`` (a multiple of block_size) the samples go to files of that many in
    ``OUT.shards/`` and ``out`` holds virtual datasets over them, read like any dataset file.
    With ``dask`` (local, local:N or tcp://HOST:PORT) the blocks are tasks on that cluster
    (:mod:`depthnav.engines`) instead of ``workers`` local processes, and the dataset is always
    sharded (``DASK_SHARD_BLOCKS`` blocks a shard unless ``shard_size`` says otherwise): the
    workers write the shards, this process only the file of virtual datasets."""
    check_worker_count(workers)
    cfg.validate()
    resolve_noise(cfg.noise, "noise")
    out = Path(out)
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise DepthnavError(f"--out {out} should end in .h5 (an HDF5 dataset file)")
    if shard_size and (shard_size < 0 or shard_size % cfg.block_size):
        raise DepthnavError(f"--shard-size {shard_size} must be a positive multiple of block_size "
                            f"({cfg.block_size}), e.g. {cfg.block_size * 20}")
    if (shard_size or dask is not None) and shard_dir(out).exists() and not overwrite and not resume:
        raise DepthnavError(f"{shard_dir(out)} already exists; pass --overwrite to replace it and {out}")
    _check_scenes_feasible(cfg)
    local = SampleGenerator(cfg) if workers == 1 and dask is None else None  # also probes the renderer early
    if local is None and cfg.renderer == "gl" and dask is None:
        scene_renderer("gl", cfg.robot, cfg.camera, cfg.scene).close()
    poses = local.poses if local is not None else trajectory_poses(cfg.trajectory, cfg.robot)
    _check_labels(cfg, poses)
    # the engine is reached (or refused) before anything is written
    with open_engine(workers, dask) as engine, OutputLock(out):
        partial = _prepare(cfg, out, resume, overwrite)
        engine.check(Probe(config_digest, (GenerateConfig, dump_yaml(cfg)), writes=partial.root,
                           reads=(partial.root / MANIFEST,)))  # written here: a worker must see this storage
        task = Task(block_worker, (dump_yaml(cfg), str(partial.root), poses),
                    local=BlockWorker(local, partial) if local is not None else None)
        layout = (ShardLayout.of(cfg, out, shard_size or cfg.block_size * DASK_SHARD_BLOCKS, partial.identity)
                  if isinstance(engine, DaskEngine) else
                  ShardLayout.of(cfg, out, shard_size, partial.identity) if shard_size else None)
        if isinstance(engine, DaskEngine):
            assert layout is not None
            return interruptible(lambda: _fill_dask(cfg, out, partial, engine, task, poses, progress, layout),
                                 cfg, out, partial, engine, layout)
        return interruptible(lambda: _fill(cfg, out, partial, engine, task, poses, progress, layout),
                             cfg, out, partial, engine, layout)


def interruptible(fill: Callable[[], GenerateResult], cfg: GenerateConfig, out: Path, partial: PartialRun,
                  engine: Engine, layout: ShardLayout | None) -> GenerateResult:
    """``fill()``, with an interrupt (Ctrl-C or SIGTERM, raised here or behind a worker's error)
    turned into the one line of :func:`_interrupted`: what was kept and how to go on."""
    try:
        return fill()
    except Exception as exc:
        behind = interrupt_behind(exc)
        if behind is None:
            raise
        _interrupted(cfg, out, partial, engine, behind, layout)
    except KeyboardInterrupt as exc:
        _interrupted(cfg, out, partial, engine, exc, layout)


def _interrupted(cfg: GenerateConfig, out: Path, partial: PartialRun, engine: Engine,
                 exc: KeyboardInterrupt, layout: ShardLayout | None) -> NoReturn:
    """Stop the engine's workers and raise the one line that says what an interrupted run kept
    and how to go on."""
    with interrupts_held():  # a second Ctrl-C must not cut this line short, nor the workers' stop
        engine.close()
        kept = 0
        if partial.root.is_dir():
            kept = len(partial.block_files(n_blocks(cfg)))  # listed, not read: the line comes at once
            if layout is not None:  # blocks held by the shards a dask run finished
                kept += sum(len(layout.blocks(k)) for k in partial.summary_files(layout.n_shards))
        if out.exists():
            how = (f"the old {out} is unchanged; rerun with --resume instead of --overwrite to finish "
                   "the new one and replace it")
        else:
            how = "rerun the same command (or add --resume) to finish"
        raise Interrupted(f"{kept} finished blocks are kept in {partial.root}; {how}", signal_name(exc)) from None


def _fill(cfg: GenerateConfig, out: Path, partial: PartialRun, engine: Engine, task: Task, poses: np.ndarray,
          progress: bool, layout: ShardLayout | None = None, from_run: FromRunFile | None = None) -> GenerateResult:
    """Generate the blocks not yet on disk (as they finish, on any engine) and assemble the file
    in this process (a from-run file with ``from_run``)."""
    total_blocks = n_blocks(cfg)
    done = partial.done_blocks(total_blocks)
    pending = BlocksLeft(total_blocks, done)
    timings = dict.fromkeys(STAGES, 0.0)
    started = time.perf_counter()
    bar = tqdm(total=cfg.samples, initial=_samples_in(cfg, done), unit="sample", desc="generate",
               disable=not progress, smoothing=0.1)
    assembler = Assembler(cfg, partial, poses, out, layout, from_run)
    try:
        assembler.ready(done)
        for block, count, spent in engine.map(task, pending, ordered=False):
            for k in STAGES:
                timings[k] += spent[k]
            bar.update(count)
            assembler.ready([block])  # the main process writes while workers work
        assembler.finish()
    finally:
        bar.close()  # before any error line
        assembler.close()
    timings["assemble"] = assembler.seconds
    return GenerateResult(out, cfg.samples, time.perf_counter() - started, len(done), timings)


def _samples_in(cfg: GenerateConfig, blocks: set[int] | range | list[int]) -> int:
    return sum(min(cfg.block_size, cfg.samples - b * cfg.block_size) for b in blocks)


def _fill_dask(cfg: GenerateConfig, out: Path, partial: PartialRun, engine: DaskEngine, task: Task,
               poses: np.ndarray, progress: bool, layout: ShardLayout) -> GenerateResult:
    """Generate the blocks not yet on disk on the cluster, each shard written by a worker once
    its blocks are done; this process merges the shards' statistics and writes the file of
    virtual datasets over them."""
    timings = dict.fromkeys((*STAGES, "shards"), 0.0)
    started = time.perf_counter()
    assembler = VirtualAssembler(cfg, partial, out, layout)
    then = Task(shard_worker, (dump_yaml(cfg), str(partial.root), layout, trajectory_family(cfg, poses),
                               run_provenance(cfg), str(shard_dir(out))))
    bar = tqdm(total=cfg.samples, unit="sample", desc="generate", disable=not progress, smoothing=0.1)
    groups = ShardsLeft(partial, layout, shard_dir(out), partial.done_blocks(n_blocks(cfg)), assembler.ready,
                        lambda blocks: bar.update(_samples_in(cfg, blocks)))
    try:
        for is_shard, result in engine.map_then(task, groups, then):
            if not is_shard:
                for k in STAGES:
                    timings[k] += result[2][k]
                bar.update(result[1])
                continue
            shard, nodes, seconds = result
            if not any((root / layout.relative(shard)).is_file() for root in (partial.root, out.parent)):
                raise DepthnavError(f"a dask worker wrote shard {shard} but this client does not see it in "
                                    f"{partial.root}; --out must be on storage every worker and the client share")
            timings["shards"] += seconds
            assembler.ready(shard, nodes)
        assembler.finish()
    finally:
        bar.close()  # before any error line
    timings["assemble"] = assembler.seconds
    return GenerateResult(out, cfg.samples, time.perf_counter() - started, groups.reused, timings)


def run(config: Path | None, overrides: list[str], out: Path, workers: int, resume: bool, overwrite: bool,
        shard_size: int = 0, dask: str | None = None, every: int | None = None, jitter: str | None = None) -> str:
    """`depthnav generate`: load the config, generate, and return the lines to print."""
    if every is not None or jitter is not None:
        raise DepthnavError("--every and --jitter choose and perturb a navigate run's states; add --from-run RUN")
    cfg = load_config(GenerateConfig, config, overrides)
    result = generate(cfg, out, workers=workers, resume=resume, overwrite=overwrite, progress=True,
                      shard_size=shard_size, dask=dask)
    rate = result.samples / max(result.seconds, 1e-9)
    return (f"wrote {result.samples} samples to {result.out} in {result.seconds:.1f} s "
            f"({rate:.0f} samples/s; {result.blocks_reused} blocks reused from an interrupted run)\n"
            f"summary: depthnav inspect {result.out}")
