"""The HDF5 dataset: its schema's key names in one place, the writer and a validating opener.

``data/README.md`` is the written spec of this schema; keep the two in step and bump
SCHEMA_VERSION on any change a reader would notice. A mixed-scene file (``scene.family: mixed``)
stores its scenes as ``scene/solids`` and ``scene/object_index`` instead of ``scene/obstacles``;
a file with backdrop walls (``scene.backdrop: walls``) adds ``scene/backdrop``; everything else,
and every cans file, is as in version 1. A file made from a navigate run's
states (``generate --from-run``) is version 2 (:data:`FROM_RUN_VERSION`): a mixed-scene file
whose trajectories differ per sample, with the ``state/*`` arrays (:data:`STATE_KEYS`) and the
``from_run`` root attribute; every other file stays version 1, byte for byte.
"""

from __future__ import annotations

import json
import posixpath
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml

from depthnav.config import CameraConfig, GenerateConfig, SceneConfig, from_dict, to_dict
from depthnav.config.backdrop import BACKDROP_WALLS
from depthnav.dataset_checksums import checksum_failure
from depthnav.errors import DepthnavError
from depthnav.objects import SOLID_COLUMNS
from depthnav.paths import require_input_file
from depthnav.stats import PixelStats

SCHEMA = "depthnav.dataset"
SCHEMA_VERSION = 1
"""The version of a file made from start poses (plain ``generate``)."""
FROM_RUN_VERSION = 2
"""The version of a file made from a navigate run's states (``generate --from-run``)."""
READABLE_VERSIONS = (SCHEMA_VERSION, FROM_RUN_VERSION)

DEPTH = "depth"
OBSTACLES = "scene/obstacles"
SOLIDS = "scene/solids"
BACKDROP = "scene/backdrop"
OBJECT_INDEX = "scene/object_index"
ANGLES = "trajectories/angles"
POSES = "trajectories/poses"
TIMES = "trajectories/times"
LABELS = "labels"
CHECKERS = ("perception", "world")
LABEL_FIELDS = ("last_free_index", "last_free_pose", "distance")
STATS = "stats"
CAMERA = "camera"
ROBOT = "robot"
STATE_VELOCITY = "state/velocity"
STATE_WORLD_POSE = "state/world_pose"
STATE_SOURCE = "state/source"
STATE_KEYS = {STATE_VELOCITY: (2, "<f8"), STATE_WORLD_POSE: (3, "<f8"), STATE_SOURCE: (2, "<i8")}
"""The per-sample arrays of a from-run file: path -> (columns, dtype)."""
FROM_RUN = "from_run"
"""Root attribute of a from-run file: JSON naming the run it was made from."""


@dataclass(frozen=True)
class FromRunFile:
    """What a from-run file (schema version 2) has beyond a mixed-scene file."""

    solid_slots: int
    """Rows of ``scene/solids`` per sample: the most solids of any of its samples."""
    from_run: str
    """The ``from_run`` attribute, JSON."""


def label_key(checker: str, name: str) -> str:
    """Dataset path of one checker's label array, e.g. ``labels/world/distance``."""
    return f"{LABELS}/{checker}/{name}"


def scene_keys(family: str = "cans", backdrop: bool = False) -> list[str]:
    """Paths of the per-sample scene arrays of a file of scene ``family`` ("cans", "mixed"), ``backdrop`` or not."""
    return ([SOLIDS, OBJECT_INDEX] if family == "mixed" else [OBSTACLES]) + ([BACKDROP] if backdrop else [])


def per_sample_keys(family: str = "cans", version: int = SCHEMA_VERSION, backdrop: bool = False) -> list[str]:
    """Paths of every per-sample array except the depth images (leading dimension: sample), for a
    file of scene ``family``, schema ``version`` and with ``backdrop`` walls or not."""
    states = list(STATE_KEYS) if version == FROM_RUN_VERSION else []
    return scene_keys(family, backdrop) + [label_key(c, n) for c in CHECKERS for n in LABEL_FIELDS] + states


def pad_solids(solids: np.ndarray, object_index: np.ndarray, slots: int) -> tuple[np.ndarray, np.ndarray]:
    """One mixed scene as stored: (slots, 8) float64 solids with NaN rows after the scene's own,
    and (slots,) int16 object index with -1 there.

    Args:
        solids: (m, 8) solids, m <= slots.
        object_index: (m,) the object each solid belongs to.
    """
    m = len(solids)
    assert m <= slots and len(object_index) == m, (m, slots, len(object_index))
    padded = np.full((slots, len(SOLID_COLUMNS)), np.nan)
    padded[:m] = solids
    index = np.full(slots, -1, dtype=np.int16)
    index[:m] = object_index
    return padded, index


def config_yaml(cfg: GenerateConfig) -> str:
    """The config as stored in a dataset (and a run's manifest): YAML as ``dump_yaml`` writes it,
    except that a cans config leaves out SceneConfig.MIXED_KEYS, a level camera
    CameraConfig.TILT_KEYS and a clean one the ``noise`` key, so such files are exactly what they were before those existed (the keys load back as
    their defaults)."""
    data = to_dict(cfg)
    if cfg.noise == "none":
        del data["noise"]
    if cfg.scene.family == "cans":
        data["scene"] = {k: v for k, v in data["scene"].items() if k not in SceneConfig.MIXED_KEYS}
    if not cfg.scene.has_backdrop:  # nor does a scene without walls hold SceneConfig.BACKDROP_KEYS
        data["scene"] = {k: v for k, v in data["scene"].items() if k not in SceneConfig.BACKDROP_KEYS}
    if cfg.camera.level:
        data["camera"] = {k: v for k, v in data["camera"].items() if k not in CameraConfig.TILT_KEYS}
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def deflate_chunk(image: np.ndarray, level: int) -> bytes:
    """One depth image encoded exactly as HDF5's deflate (gzip) filter stores a chunk.

    The bytes go to the file with ``write_direct_chunk``, so workers compress in parallel and
    any HDF5 reader decodes them with the standard filter. (The shuffle filter was measured to
    make these images larger and slower to write, so it is not used.)
    """
    return zlib.compress(np.ascontiguousarray(image, dtype="<f4").tobytes(), level)


class DatasetWriter:
    """Writes one dataset file; fill every sample with :meth:`write_block`, then :meth:`finish`."""

    def __init__(self, path: Path, cfg: GenerateConfig, n_cans: int, angles: np.ndarray,
                 poses: np.ndarray, times: np.ndarray, provenance: dict[str, Any],
                 from_run: FromRunFile | None = None) -> None:
        """Args:
            from_run: write a from-run file (version 2) with these solid rows and attribute.
        """
        n, h, w = cfg.samples, cfg.camera.height, cfg.camera.width
        version = SCHEMA_VERSION if from_run is None else FROM_RUN_VERSION
        self.file = h5py.File(path, "w")
        f = self.file
        f.attrs["schema"] = SCHEMA
        f.attrs["schema_version"] = version
        f.attrs["n_samples"] = n
        f.attrs["seed"] = cfg.seed
        f.attrs["split"] = cfg.split
        f.attrs["renderer"] = cfg.renderer
        f.attrs["config"] = config_yaml(cfg)
        f.attrs["provenance"] = json.dumps(provenance, sort_keys=True)
        if from_run is not None:
            f.attrs[FROM_RUN] = from_run.from_run
        depth = f.create_dataset(DEPTH, shape=(n, h, w), dtype="<f4", chunks=(1, h, w),
                                 compression="gzip",
                                 compression_opts=cfg.compression_level, fillvalue=np.nan)
        depth.attrs["units"] = "m"
        depth.attrs["kind"] = "z-depth; NaN where the sensor returns nothing"
        rows = min(cfg.block_size, n)  # per-sample arrays: one chunk per written block, gzip
        packed = {"compression": "gzip", "compression_opts": cfg.compression_level}
        self.keys = per_sample_keys(cfg.scene.family, version, cfg.scene.has_backdrop)
        _create_scene(f, cfg, n_cans, cfg.scene.solid_slots if from_run is None else from_run.solid_slots, rows, packed)
        n_angles = len(angles)
        labels = f.create_group(LABELS)
        labels.attrs["collision_free_threshold"] = cfg.labels.collision_free_threshold
        labels.attrs["min_check_x"] = cfg.labels.min_check_x
        for checker in CHECKERS:
            f.create_dataset(label_key(checker, "last_free_index"), shape=(n, n_angles), dtype="<i2",
                             chunks=(rows, n_angles), **packed)
            f.create_dataset(label_key(checker, "last_free_pose"), shape=(n, n_angles, 3), dtype="<f4",
                             chunks=(rows, n_angles, 3), **packed)
            f.create_dataset(label_key(checker, "distance"), shape=(n, n_angles), dtype="<f4",
                             chunks=(rows, n_angles), **packed)
            f[label_key(checker, "distance")].attrs["units"] = "m"
        for key, (columns, dtype) in (STATE_KEYS.items() if from_run is not None else ()):
            f.create_dataset(key, shape=(n, columns), dtype=dtype, chunks=(rows, columns), **packed)
        f.create_dataset(ANGLES, data=angles, fletcher32=True).attrs["units"] = "rad"
        f.create_dataset(POSES, data=poses, fletcher32=True).attrs["columns"] = ["x", "y", "heading"]
        f.create_dataset(TIMES, data=times, fletcher32=True).attrs["units"] = "s"
        for key, value in vars(cfg.trajectory).items():
            f[POSES].attrs[key] = value
        camera = f.create_group(CAMERA)
        for key, value in vars(cfg.camera).items():
            if not (cfg.camera.level and key in CameraConfig.TILT_KEYS):  # level files as they always were
                camera.attrs[key] = value
        robot = f.create_group(ROBOT)
        for key, value in vars(cfg.robot).items():
            robot.attrs[key] = value

    def write_block(self, start: int, chunks: list[bytes], arrays: dict[str, np.ndarray]) -> None:
        """Write samples start .. start + len(chunks) - 1.

        Args:
            chunks: each sample's depth image encoded by :func:`deflate_chunk`.
            arrays: every key of :func:`per_sample_keys` (of the file's scene family and
                version) with a leading dimension of len(chunks).
        """
        depth = self.file[DEPTH]
        for i, chunk in enumerate(chunks):
            depth.id.write_direct_chunk((start + i, 0, 0), chunk)
        stop = start + len(chunks)
        for key in self.keys:
            self.file[key][start:stop] = arrays[key]

    def finish(self, stats: PixelStats) -> None:
        """Store the per-pixel statistics and close the file."""
        _write_stats(self.file, stats)
        self.file.attrs["complete"] = True
        self.file.close()

    def close(self) -> None:
        self.file.close()


def _write_stats(f: h5py.File, stats: PixelStats) -> None:
    group = f.create_group(STATS)
    group.attrs["n_images"] = stats.n_images
    checked = {"fletcher32": True}  # uncompressed: HDF5's checksum makes a damaged byte an error on reading
    group.create_dataset("mean", data=stats.mean, **checked).attrs["units"] = "m"
    group.create_dataset("std", data=stats.std, **checked).attrs["units"] = "m"
    group.create_dataset("valid_fraction", data=stats.valid_fraction, **checked)
    group.create_dataset("count", data=stats.count, **checked)


def write_virtual(path: Path, cfg: GenerateConfig, shards: list[Path], stats: PixelStats,
                  provenance: dict[str, Any], counts: list[int] | None = None, template: Path | None = None) -> None:
    """The top-level file of a sharded dataset: every per-sample array (the depth images
    included) an HDF5 virtual dataset over the ``shards`` (complete dataset files of consecutive
    samples, in order, named relative to ``path``'s directory), the shared arrays and groups
    copied from the first, the statistics ``stats`` merged over all of them.

    Args:
        counts: the shards' sample counts, when known (else each shard is opened to read it).
        template: where the first shard is now, when not yet at ``path.parent / shards[0]``.
    """
    with h5py.File(path, "w") as top, h5py.File(template or path.parent / shards[0], "r") as first:
        for key, value in first.attrs.items():
            top.attrs[key] = value
        top.attrs["n_samples"] = cfg.samples
        top.attrs["config"] = config_yaml(cfg)
        top.attrs["provenance"] = json.dumps(provenance, sort_keys=True)
        top.attrs["shards"] = json.dumps([str(s) for s in shards])
        sample_keys = [DEPTH, *per_sample_keys(cfg.scene.family, backdrop=cfg.scene.has_backdrop)]
        if counts is None:
            counts = []
            for shard in shards:
                with h5py.File(path.parent / shard, "r") as f:
                    counts.append(int(f.attrs["n_samples"]))
        for key in sample_keys:
            source = first[key]
            layout = h5py.VirtualLayout(shape=(cfg.samples, *source.shape[1:]), dtype=source.dtype)
            start = 0
            for shard, count in zip(shards, counts):
                layout[start:start + count] = h5py.VirtualSource(str(shard), key, shape=(count, *source.shape[1:]))
                start += count
            parent = top.require_group(posixpath.dirname(key)) if "/" in key else top
            made = parent.create_virtual_dataset(posixpath.basename(key), layout, fillvalue=source.fillvalue)
            for name, value in source.attrs.items():
                made.attrs[name] = value
        for name in first:
            if name == STATS or name in sample_keys:
                continue
            if isinstance(first[name], h5py.Group) and any(k.startswith(name + "/") for k in sample_keys):
                for attr, value in first[name].attrs.items():  # labels/: its own attributes only
                    top[name].attrs[attr] = value
                continue
            first.copy(first[name], top, name)
        _write_stats(top, stats)
        top.attrs["complete"] = True


def _create_scene(f: h5py.File, cfg: GenerateConfig, n_cans: int, slots: int, rows: int,
                  packed: dict[str, Any]) -> None:
    """The per-sample scene datasets of ``cfg``'s scene: (n, n_cans, 4) cans or a mixed scene's
    ``slots`` solid rows, and with backdrop walls their (n, 3, 8) solids, NaN rows where absent."""
    n = cfg.samples
    if cfg.scene.family == "mixed":
        _create_solids(f, n, slots, rows, packed)
    else:
        obstacles = f.create_dataset(OBSTACLES, shape=(n, n_cans, 4), dtype="<f8",
                                     **({"chunks": (rows, n_cans, 4), **packed} if n_cans else {}))
        obstacles.attrs["columns"] = ["x", "y", "radius", "height"]
        obstacles.attrs["units"] = "m"
    if cfg.scene.has_backdrop:
        walls = f.create_dataset(BACKDROP, shape=(n, len(BACKDROP_WALLS), len(SOLID_COLUMNS)), dtype="<f8",
                                 chunks=(rows, len(BACKDROP_WALLS), len(SOLID_COLUMNS)), fillvalue=np.nan, **packed)
        walls.attrs["columns"], walls.attrs["walls"] = list(SOLID_COLUMNS), list(BACKDROP_WALLS)


def _create_solids(f: h5py.File, n: int, slots: int, rows: int, packed: dict[str, Any]) -> None:
    """The mixed scene datasets: (n, slots, 8) float64 solids, NaN-padded, and (n, slots) int16
    object index, -1-padded; chunks of ``rows`` samples, compressed as ``packed`` says."""
    solids = f.create_dataset(SOLIDS, shape=(n, slots, len(SOLID_COLUMNS)), dtype="<f8",
                              chunks=(rows, slots, len(SOLID_COLUMNS)), fillvalue=np.nan, **packed)
    solids.attrs["columns"] = list(SOLID_COLUMNS)
    solids.attrs["units"] = "m; yaw rad; kind a code"
    solids.attrs["kinds"] = "0 cylinder (radius half_a), 1 box (half-lengths half_a, half_b, turned by yaw)"
    index = f.create_dataset(OBJECT_INDEX, shape=(n, slots), dtype="<i2", chunks=(rows, slots),
                             fillvalue=-1, **packed)
    index.attrs["kind"] = "the object (0, 1, ...) each solid belongs to; -1 for padding"


def open_dataset(path: Path) -> h5py.File:
    """Open a finished depthnav dataset read-only, or raise a one-line DepthnavError saying why not."""
    path = require_input_file(path, "", f"create it with `depthnav generate --out {path}`",
                              "give a dataset file written by `depthnav generate`")
    if not h5py.is_hdf5(path):
        raise DepthnavError(f"{path} is not an HDF5 file (corrupt or another format); "
                            "regenerate it with `depthnav generate`")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DepthnavError(f"{path} cannot be read as HDF5 ({str(exc).splitlines()[0]}); "
                            "regenerate it with `depthnav generate`") from None
    schema = f.attrs.get("schema")
    if schema != SCHEMA:
        f.close()
        raise DepthnavError(f"{path} is not a depthnav dataset (no '{SCHEMA}' schema attribute); "
                            "give a file written by `depthnav generate`")
    version = int(f.attrs.get("schema_version", -1))
    if version not in READABLE_VERSIONS:
        f.close()
        raise DepthnavError(f"{path} has dataset schema version {version}, this depthnav reads "
                            f"{', '.join(map(str, READABLE_VERSIONS))}; regenerate it with this version")
    try:
        cfg: GenerateConfig | None = stored_config(f)
    except (DepthnavError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        cfg = None  # the consistency check below says so, once the arrays are known to be there
    required = (DEPTH, ANGLES, POSES, STATS,  # labels: per use
                *scene_keys(cfg.scene.family if cfg else "cans", cfg is not None and cfg.scene.has_backdrop),
                *(STATE_KEYS if version == FROM_RUN_VERSION else ()))
    missing = [k for k in required if k not in f]
    if missing or not f.attrs.get("complete", False):
        f.close()
        raise DepthnavError(f"{path} is incomplete or damaged (missing {', '.join(missing) or 'the complete flag'}); "
                            "regenerate it with `depthnav generate --overwrite`")
    problem = _inconsistency(f, cfg, version) or checksum_failure(f)
    if problem:
        f.close()
        raise DepthnavError(f"{path} is damaged ({problem}); regenerate it with `depthnav generate --overwrite`")
    problem = _missing_shards(f, path)
    if problem:
        f.close()
        raise DepthnavError(problem)
    return f


def _missing_shards(f: h5py.File, path: Path) -> str | None:
    """What is missing of a sharded file's shards (HDF5 would read a missing shard's samples as
    the fill value, silently), or None."""
    if "shards" not in f.attrs:
        return None
    shards = json.loads(f.attrs["shards"])
    missing = [s for s in shards if not (path.parent / s).is_file()]
    if not missing:
        return None
    return (f"{path} is a sharded dataset but {len(missing)} of its {len(shards)} shard files are missing "
            f"(e.g. {path.parent / missing[0]}); move it together with its {posixpath.dirname(shards[0])}/ "
            "directory, or regenerate it with `depthnav generate --overwrite`")


def _inconsistency(f: h5py.File, cfg: GenerateConfig | None, version: int) -> str | None:
    """What disagrees inside an opened file of schema ``version`` (its stored config ``cfg``, None
    when unreadable, its sample count and array shapes), or None."""
    if cfg is None:
        return "its stored config cannot be read"
    n = int(f.attrs.get("n_samples", -1))
    a, p = cfg.trajectory.n_angles, int(round(cfg.trajectory.horizon / cfg.trajectory.pose_dt)) + 1
    expected = {DEPTH: (n, cfg.camera.height, cfg.camera.width), ANGLES: (a,), POSES: (a, p, 3)}
    if cfg.scene.family == "mixed":  # a from-run file has as many solid rows as its fullest world
        slots = f[SOLIDS].shape[1] if version == FROM_RUN_VERSION and f[SOLIDS].ndim == 3 else cfg.scene.solid_slots
        expected[SOLIDS] = (n, slots, len(SOLID_COLUMNS))
        expected[OBJECT_INDEX] = (n, slots)
    else:
        expected[OBSTACLES] = (n, cfg.scene.n_cans, 4)
    if cfg.scene.has_backdrop:
        expected[BACKDROP] = (n, len(BACKDROP_WALLS), len(SOLID_COLUMNS))
    for checker in CHECKERS:
        expected[label_key(checker, "last_free_index")] = (n, a)
        expected[label_key(checker, "last_free_pose")] = (n, a, 3)
        expected[label_key(checker, "distance")] = (n, a)
    for key, (columns, _) in (STATE_KEYS.items() if version == FROM_RUN_VERSION else ()):
        expected[key] = (n, columns)
    for key, shape in expected.items():
        if key in f and tuple(f[key].shape) != shape:
            return f"{key} has shape {tuple(f[key].shape)}, its config and n_samples say {shape}"
    return None


def stored_config(f: h5py.File) -> GenerateConfig:
    """The resolved generation config stored in an open dataset."""
    try:
        data = yaml.safe_load(f.attrs["config"])
    except (yaml.YAMLError, KeyError):
        raise DepthnavError(f"{f.filename} holds a damaged config attribute; regenerate it") from None
    return from_dict(GenerateConfig, data)
