"""Datasets for training: raw depth images from the HDF5 file and the head's targets.

The file is opened lazily in each process (DataLoader workers included): an h5py handle must not
cross a fork. Targets are small and computed once from the stored distances.
"""

from __future__ import annotations

import hashlib
import signal
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from depthnav.config import GenerateConfig, embodiment_differences
from depthnav.dataset import ANGLES, CAMERA, DEPTH, READABLE_VERSIONS, STATS, label_key, open_dataset, stored_config
from depthnav.engines.orphans import quiet_orphan
from depthnav.errors import DepthnavError
from depthnav.learn.targets import best_angle_index, collision_free_targets, regression_targets
from depthnav.noise import SensorNoise
from depthnav.rng import STREAMS


@dataclass
class DatasetMeta:
    """What training needs to know about one file, read once."""

    path: Path
    n_samples: int
    image_size: tuple[int, int]
    """(height, width) pixels."""
    angles: np.ndarray
    threshold: float
    schema_version: int
    seed: int
    split: str
    camera: dict[str, float]
    mean: np.ndarray
    std: np.ndarray
    valid_fraction: np.ndarray
    count: np.ndarray
    """(H, W) int64 valid values per pixel behind ``mean`` and ``std`` (what merging weighs them by)."""
    distance: np.ndarray
    """(N, A) the chosen checker's free distance per angle, metres."""
    embodiment: GenerateConfig
    """The file's resolved generation config (robot, camera, scene, trajectory, labels)."""
    fingerprint: str = ""
    """64 hex digits: SHA-256 of what is read here (:func:`fingerprint`), which a checkpoint
    records so ``--resume`` knows another file of the same seed, split and size."""


def read_meta(path: Path, labels: str) -> DatasetMeta:
    """Read a dataset's metadata and the chosen labels, with one-line errors for bad files (one
    whose superblock reads but whose objects do not is damaged, and named so)."""
    try:
        return _read_meta(path, labels)
    except (OSError, KeyError) as exc:  # h5py: a damaged object header, chunk or attribute
        if isinstance(exc, OSError) and (exc.errno is not None or "errno = " in str(exc)):
            raise  # the system's error (permissions, I/O), which the command names as such
        why = str(exc.args[0] if exc.args else type(exc).__name__).splitlines()[0][:160]
        raise DepthnavError(f"{path} is damaged ({why}); regenerate it with `depthnav generate`") from None


def _read_meta(path: Path, labels: str) -> DatasetMeta:
    """:func:`read_meta`, letting h5py's errors out."""
    with open_dataset(path) as f:
        key = label_key(labels, "distance")
        if key not in f:
            raise DepthnavError(f"{path} has no '{labels}' labels ({key}); pass --labels with one "
                                "of the checkers it holds, or regenerate it")
        n = int(f[DEPTH].shape[0])
        if n == 0:
            raise DepthnavError(f"{path} holds no samples; generate it with --samples > 0")
        if not np.any(f[STATS]["valid_fraction"][:] > 0):
            raise DepthnavError(f"{path} holds no valid depth at all (every pixel of every image is no-return); "
                                "check its camera settings and regenerate it")
        meta = DatasetMeta(
            path=Path(path), n_samples=n, image_size=tuple(f[DEPTH].shape[1:]),
            angles=f[ANGLES][:], threshold=float(f["labels"].attrs["collision_free_threshold"]),
            schema_version=int(f.attrs["schema_version"]), seed=int(f.attrs["seed"]),
            split=str(f.attrs["split"]), camera={k: float(v) for k, v in f[CAMERA].attrs.items()},
            mean=f[STATS]["mean"][:], std=f[STATS]["std"][:], valid_fraction=f[STATS]["valid_fraction"][:],
            count=_counts(f[STATS], n), distance=_finite(f[key][:], path, key), embodiment=stored_config(f))
        meta.fingerprint = fingerprint(str(f.attrs["config"]), meta, key)
        return meta


def fingerprint(config: str, meta: DatasetMeta, label_key: str) -> str:
    """64 hex digits: SHA-256 over a file's stored config text, schema version, seed, split,
    sample count, per-pixel stats (mean, std, count) and label distances (``label_key``'s) as
    :func:`read_meta` read them: different for another file of the same seed, split and size
    (other scenes, noise or stats) without reading its images."""
    digest = hashlib.sha256(f"{config}\n{meta.schema_version}:{meta.seed}:{meta.split}:{meta.n_samples}:"
                            f"{label_key}".encode())
    for array in (meta.mean, meta.std, meta.count, meta.distance):
        value = np.ascontiguousarray(array)
        digest.update(f"{value.dtype.str}{value.shape}".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def _counts(stats: h5py.Group, n: int) -> np.ndarray:
    """(H, W) int64 valid values per pixel: ``stats/count``, or valid_fraction x n for a file without it."""
    if "count" in stats:
        return stats["count"][:].astype(np.int64)
    return np.rint(stats["valid_fraction"][:] * n).astype(np.int64)


def _finite(values: np.ndarray, path: Path, key: str) -> np.ndarray:
    if not np.isfinite(values).all():
        raise DepthnavError(f"{path} is damaged: {key} holds NaN or infinite distances; regenerate it")
    return values


COMPATIBLE_SCHEMA_VERSIONS = frozenset(READABLE_VERSIONS)
"""Dataset schema versions that train and validate together: every version
:func:`depthnav.dataset.open_dataset` reads (1: start-pose files; 2: on-policy files from
``generate --from-run``, the same arrays plus ``state/...``)."""


def check_same_grid(a: DatasetMeta, b: DatasetMeta) -> None:
    """Refuse two files whose samples cannot meet in one run: schema versions outside
    :data:`COMPATIBLE_SCHEMA_VERSIONS`, different image sizes or angle grids."""
    if not {a.schema_version, b.schema_version} <= COMPATIBLE_SCHEMA_VERSIONS:
        raise DepthnavError(f"schema versions differ: {a.path} is {a.schema_version}, {b.path} is "
                            f"{b.schema_version}; regenerate one of them")
    if a.image_size != b.image_size:
        raise DepthnavError(f"image sizes differ: {a.path} is {a.image_size}, {b.path} is "
                            f"{b.image_size}; generate both with the same camera")
    if a.angles.shape != b.angles.shape or not np.allclose(a.angles, b.angles):
        raise DepthnavError(f"{a.path} and {b.path} use different angle grids; generate both "
                            "with the same trajectory config")


def check_compatible(train: DatasetMeta, val: DatasetMeta, force: bool = False) -> list[str]:
    """Refuse a validation file that cannot be compared with the training file; with ``force``
    a different robot, camera intrinsics or labels (same image size and angles) is accepted and
    returned as the lines to warn about and record."""
    check_same_grid(train, val)
    check_held_out(train, val)
    differ = embodiment_differences(train.embodiment, val.embodiment)
    if not differ:
        return []
    message = (f"{train.path} and {val.path} were generated for different embodiments "
               f"({'; '.join(differ[:4])})")
    if not force:
        raise DepthnavError(message + "; generate both with the same robot, camera, trajectory and labels, "
                            "or pass --force")
    return [message]


def check_held_out(train: DatasetMeta, val: DatasetMeta) -> None:
    """Refuse a validation file drawn from the training file's scenes (same seed and split)."""
    if (train.seed, train.split) == (val.seed, val.split):
        raise DepthnavError(f"{val.path} has the same scenes as {train.path} (seed {val.seed}, split "
                            f"{val.split}); make the held-out file with --split test")


def check_training_files(metas: list[DatasetMeta]) -> None:
    """Refuse training files that cannot be mixed: each must share the first's image size, angle
    grid and embodiment (robot, camera, trajectory, labels)."""
    first = metas[0]
    for meta in metas[1:]:
        check_same_grid(first, meta)
        differ = embodiment_differences(first.embodiment, meta.embodiment)
        if differ:
            raise DepthnavError(f"{first.path} and {meta.path} were generated for different embodiments "
                                f"({'; '.join(differ[:4])}); generate every --data with the same robot, "
                                "camera, trajectory and labels")


def targets_for(meta: DatasetMeta, head: str, tie_tolerance: float) -> np.ndarray:
    """The head's targets for every sample: (N,) angles, (N,) classes or (N, A) 0/1."""
    if head == "collision_free":
        return collision_free_targets(meta.distance, meta.threshold)
    if head == "best_angle":
        return best_angle_index(meta.distance, tie_tolerance)
    return regression_targets(meta.distance, meta.angles, tie_tolerance)


MIB = 1024 * 1024


def images_nbytes(meta: DatasetMeta) -> int:
    """Bytes the file's depth images take decompressed, as float32."""
    h, w = meta.image_size
    return meta.n_samples * h * w * 4


class DepthDataset(Dataset):
    """(depth (H, W) float32 metres with NaN, target) pairs from one HDF5 file.

    With ``in_memory`` every image is decompressed once, block by block, into one (N, H, W)
    tensor and batches are gathered from it; otherwise each image of a batch is inflated from its
    own chunk of the file (the schema stores one gzip chunk per image), straight into the batch. Either way :meth:`__getitems__` returns a whole batch, so a
    DataLoader built by :func:`make_loader` does no per-sample work; the images, and with the same
    sampler the batches, are identical in both modes.
    """

    def __init__(self, path: Path, targets: np.ndarray, in_memory: bool = False,
                 noise: SensorNoise | None = None) -> None:
        self.path = Path(path)
        self.targets = torch.from_numpy(np.ascontiguousarray(targets))
        self._file: h5py.File | None = None
        self.images: torch.Tensor | None = _read_all(self.path) if in_memory else None
        self.noise = noise
        self.epoch: int | None = first_epoch(noise)
        """Keys the noise of each sample with the sample (and, for a stream keyed by (epoch,
        sample) such as ``train/augment``, this epoch); set it before each epoch's loader."""

    def __len__(self) -> int:
        return len(self.targets)

    def _depth(self) -> h5py.Dataset:
        if self._file is None:  # opened in the process that reads
            self._file = _open_images(self.path)
        return self._file[DEPTH]

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        depth, target = self.__getitems__([index])
        return depth[0], target[0]

    @property
    def in_memory(self) -> bool:
        """Whether the images were decompressed into memory (then no loader workers are needed)."""
        return self.images is not None

    def __getitems__(self, indices: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch of ``indices`` (any order; a repeated index repeats its sample): ((B, H, W)
        depth, (B, ...) targets), with each image's noise (when set) drawn for its index and the
        current epoch."""
        images, targets = self.clean(indices)
        return noisy(self.noise, self.epoch, images, indices), targets

    def clean(self, indices: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch of ``indices`` without noise: ((B, H, W) depth, (B, ...) targets)."""
        idx = torch.as_tensor(indices, dtype=torch.int64)
        if self.images is not None:
            return self.images[idx], self.targets[idx]
        depth = self._depth()
        out = np.empty((len(indices), *depth.shape[1:]), dtype=np.float32)
        raw = depth.compression == "gzip" and not depth.shuffle and depth.dtype == np.dtype("<f4")
        for j, i in enumerate(indices):
            try:
                if raw:  # one image per chunk (the schema's layout): inflate it directly
                    _, chunk = depth.id.read_direct_chunk((int(i), 0, 0))
                    out[j] = np.frombuffer(zlib.decompress(chunk), dtype="<f4").reshape(out.shape[1:])
                else:
                    depth.read_direct(out, np.s_[int(i)], np.s_[j])
            except (OSError, ValueError, zlib.error) as exc:
                raise DepthnavError(f"{self.path} is damaged: depth image {i} cannot be read "
                                    f"({str(exc).splitlines()[0][:80]}); regenerate it with `depthnav generate`") from None
        if np.isinf(out).any():
            raise DepthnavError(f"{self.path} is damaged: its depth images hold infinite values (no return is NaN); "
                                "regenerate it with `depthnav generate`")
        return torch.from_numpy(out), self.targets[idx]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_file"] = None
        return state


def first_epoch(noise: SensorNoise | None) -> int | None:
    """0 when ``noise`` is keyed by (epoch, sample), as ``train/augment`` is; None otherwise."""
    return 0 if noise is not None and STREAMS[noise.stream].arity == 2 else None


def noisy(noise: SensorNoise | None, epoch: int | None, images: torch.Tensor, indices: list[int]) -> torch.Tensor:
    """``images`` (B, H, W) with each one's noise drawn for its sample index (and ``epoch``, for a
    stream keyed by both); ``images`` itself without ``noise``."""
    if noise is None:
        return images
    keys = [(int(i),) if epoch is None else (epoch, int(i)) for i in indices]
    return torch.from_numpy(noise.batch(images.numpy(), keys))


def _read_all(path: Path, block: int = 500) -> torch.Tensor:
    """Every depth image of ``path`` as one (N, H, W) float32 tensor, decompressed block-wise."""
    with _open_images(path) as f:
        depth = f[DEPTH]
        out = torch.empty(depth.shape, dtype=torch.float32)
        view = out.numpy()
        for start in range(0, depth.shape[0], block):
            stop = min(start + block, depth.shape[0])
            try:
                depth.read_direct(view, np.s_[start:stop], np.s_[start:stop])
            except OSError as exc:
                raise DepthnavError(f"{path} is damaged: depth images {start}..{stop - 1} cannot be read "
                                    f"({str(exc).splitlines()[0][:80]}); regenerate it with `depthnav generate`") from None
    if torch.isinf(out).any():
        raise DepthnavError(f"{path} is damaged: its depth images hold infinite values (no return is NaN); "
                            "regenerate it with `depthnav generate`")
    return out


def _open_images(path: Path) -> h5py.File:
    """``path`` opened to read its images: a file that became unreadable after its metadata was
    read (truncated or replaced while a run uses it) is one line naming it, not an OSError that
    the command would pin on whichever file it opened last (a checkpoint, a --val file)."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise DepthnavError(f"{path} cannot be read as HDF5 ({str(exc).splitlines()[0][:160]}); "
                            "regenerate it with `depthnav generate`") from None


def _whole_batch(batch: Any) -> Any:
    """The collate function for :meth:`DepthDataset.__getitems__`: the batch is already built."""
    return batch


def make_loader(dataset: Dataset, batch_size: int, shuffle: bool, generator: torch.Generator | None = None,
                num_workers: int = 0, batch_sampler: Any = None) -> DataLoader:
    """The DataLoader every training, evaluation and caching pass uses: the sampler is torch's own
    (so the order for a given generator is what it always was) unless a ``batch_sampler`` gives
    the batches (a torchrun rank's share), batches come whole from ``__getitems__`` when the
    dataset has it, and worker processes only read from the file."""
    batched = hasattr(dataset, "__getitems__")
    in_memory = bool(getattr(dataset, "in_memory", False))
    workers = 0 if in_memory else num_workers
    sizes: dict[str, Any] = ({"batch_sampler": batch_sampler} if batch_sampler is not None else
                             {"batch_size": batch_size, "shuffle": shuffle})
    # The generator also seeds the loader's workers, so with it the loader draws nothing from
    # torch's global random state (dropout's), with a batch sampler too.
    return _QuietLoader(dataset, num_workers=workers, collate_fn=_whole_batch if batched else None,
                        worker_init_fn=_ignore_ctrl_c if workers else None, generator=generator, **sizes)


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class _QuietLoader(DataLoader):
    """A DataLoader whose worker processes never see Ctrl-C: Ctrl-C and SIGTERM are blocked while
    they start (a signal arriving then waits for the main process), and each worker ignores
    Ctrl-C before unblocking them. The main process stops the workers and says what was kept."""

    def __iter__(self) -> Any:
        if not self.num_workers:
            return super().__iter__()
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            batches = super().__iter__()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        return _one_line(batches)


def _one_line(batches: Any) -> Any:
    """``batches`` with a DepthnavError raised in a worker (torch raises it again here with the
    worker's traceback as its message) cut back to its own line."""
    try:
        yield from batches
    except DepthnavError as exc:
        lines = [line for line in str(exc).splitlines() if line.strip()]
        if len(lines) < 2:
            raise
        prefix = f"{type(exc).__module__}.{type(exc).__qualname__}: "
        raise DepthnavError(lines[-1][len(prefix):] if lines[-1].startswith(prefix) else lines[-1]) from None


def _ignore_ctrl_c(worker_id: int) -> None:
    """A loader worker's start: Ctrl-C ignored, silent once the main process is gone or drops
    a request (:func:`~depthnav.engines.orphans.quiet_orphan`), then the stop signals unblocked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    quiet_orphan(forked=True)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
