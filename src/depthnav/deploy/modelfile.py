"""The model-file format: what travels inside every exported file, and the one loader.

Every file written by `depthnav export` (TorchScript ``.pt``, torch.export ``.pt2``, ONNX
``.onnx``) carries a JSON document named ``depthnav.json`` (TorchScript and torch.export extra
files, ONNX metadata_props) whose ``format`` is ``depthnav.model``. Its ``generation`` entry is
the full resolved generation config of the training data (robot, camera, scene, trajectory,
labels), so whoever uses the model (predict, navigate) takes the robot, the sensor and the
trajectory family from it. The README's "Model files" section lists every key.
"""

from __future__ import annotations

import json
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from depthnav.config import GenerateConfig, from_dict, to_dict
from depthnav.deploy.onnx_digest import onnx_damage
from depthnav.errors import ConfigError, DepthnavError
from depthnav.paths import require_input_file, saved_torch_kind, zip_damage
from depthnav.trajectory import departure_angles

META_FILE = "depthnav.json"
META_FORMAT = "depthnav.model"
META_VERSION = 2
"""Version 2 added ``generation``; files of version 1 must be exported again."""

OUTPUTS = {"collision_free": "(B, A) probability that each angle is collision-free",
           "best_angle": "(B, A) softmax over the angles",
           "regression": "(B,) departure angle, radians"}


def embodiment_metadata(embodiment: GenerateConfig, head: str, arch: str) -> dict[str, Any]:
    """The metadata that follows from the training data's embodiment and the network's head."""
    cam = embodiment.camera
    return {"format": META_FORMAT, "version": META_VERSION, "head": head, "arch": arch,
            "angles": departure_angles(embodiment.trajectory).tolist(), "image_size": [cam.height, cam.width],
            "camera": to_dict(cam), "threshold": float(embodiment.labels.collision_free_threshold),
            "generation": to_dict(embodiment), "output": OUTPUTS[head]}


def model_embodiment(meta: dict[str, Any]) -> GenerateConfig:
    """The generation config a model file carries."""
    return from_dict(GenerateConfig, meta["generation"])


@dataclass
class LoadedModel:
    """An exported model and its metadata, callable on (B, H, W) float32 numpy depth."""

    path: Path | None
    """The file it came from (None for an in-memory model, as in the benchmarks)."""
    meta: dict[str, Any]
    run: Callable[[np.ndarray], np.ndarray]
    threads: int | None = None
    """The intra-op threads it was loaded with (None: the runtime's default)."""

    @property
    def angles(self) -> np.ndarray:
        return np.asarray(self.meta["angles"])

    @property
    def head(self) -> str:
        return str(self.meta["head"])

    @property
    def embodiment(self) -> GenerateConfig:
        return model_embodiment(self.meta)

    def warm_up(self) -> None:
        """One call on a constant image: one-time kernel set-up is then not counted as latency."""
        h, w = self.meta["image_size"]
        self.run(np.full((1, h, w), 2.0, np.float32))


def in_memory_model(module: Any, meta: dict[str, Any]) -> LoadedModel:
    """A torch module (a DeployedModel) used as if loaded from a file with ``meta``."""
    import torch

    def run(depth: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))).numpy()

    return LoadedModel(None, meta, run)


def load_model(path: Path, threads: int | None = None) -> LoadedModel:
    """Load a file written by `depthnav export` (any format), or raise a one-line error.

    ``threads``: intra-op threads of its inference (torch's, process-wide, or the ONNX
    session's); None leaves the runtime's default (every core). An ``.onnx`` file runs in ONNX
    Runtime, the fastest batch-1 path (see :func:`onnx_session_options`); torch is not imported."""
    path = require_input_file(path, "model file", "write one with `depthnav export`",
                              "give a file written by `depthnav export`")
    not_ours = DepthnavError(f"{path} is not a depthnav model file; give one written by `depthnav export`")
    if saved_torch_kind(path) == "checkpoint":
        raise DepthnavError(f"{path} is a training checkpoint, not an exported model; export it with "
                            f"`depthnav export --checkpoint {path} --out MODEL.pt`")
    if path.suffix == ".onnx":
        damage = onnx_damage(path)
        if damage is not None:
            raise DepthnavError(f"model file {path} is damaged ({damage}); export it again with `depthnav export`")
        module, text = _load_onnx(path, not_ours, threads)
    else:
        damage = zip_damage(path)
        if damage is not None:
            raise DepthnavError(f"model file {path} is damaged ({damage}); export it again with `depthnav export`")
        module, text = _load_torch(path, not_ours)
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
    meta = _parse_meta(path, text, not_ours)
    if path.suffix == ".onnx":
        return LoadedModel(path, meta, module, threads)
    loaded = in_memory_model(module, meta)
    loaded.path, loaded.threads = path, threads
    return loaded


def _load_torch(path: Path, not_ours: DepthnavError) -> tuple[Any, str]:
    try:
        import torch
    except ImportError:
        raise DepthnavError(f"model file {path} needs PyTorch to load: pip install 'depthnav[learn]'") from None
    extra = {META_FILE: ""}
    quiet = logging.getLogger("torch.export")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # torch logs a traceback before raising on a file that is not its own
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            if path.suffix == ".pt2":
                module = torch.export.load(str(path), extra_files=extra).module()
            else:
                module = torch.jit.load(str(path), _extra_files=extra)
    except Exception:  # torch raises many types for files that are not its own
        raise not_ours from None
    finally:
        quiet.setLevel(level)
    return module, extra[META_FILE]


def _load_onnx(path: Path, not_ours: DepthnavError,
               threads: int | None = None) -> tuple[Callable[[np.ndarray], np.ndarray], str]:
    try:
        import onnxruntime as ort
    except ImportError:
        raise DepthnavError("ONNX models need onnxruntime; pip install 'depthnav[onnx]'") from None
    try:
        session = ort.InferenceSession(str(path), onnx_session_options(threads), providers=["CPUExecutionProvider"])
        # The file's metadata_props, as ONNX Runtime reads them: the onnx package (about 1 s of
        # CPU to import, most of it ml_dtypes) is not needed to run a model.
        props = dict(session.get_modelmeta().custom_metadata_map)
    except Exception:
        raise not_ours from None
    name, outputs = session.get_inputs()[0].name, [session.get_outputs()[0].name]
    return (lambda d: session.run(outputs, {name: np.ascontiguousarray(d, np.float32)})[0]), props.get(META_FILE, "")


def onnx_session_options(threads: int | None) -> Any:
    """ONNX Runtime options for batch-1 latency: every graph optimisation (batch norm and ReLU
    fused into convolutions, blocked convolution layouts), nodes run one after another, and
    ``threads`` intra-op threads (None: one per core); never an inter-op pool of its own."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.inter_op_num_threads = 1
    if threads is not None:
        options.intra_op_num_threads = threads
    return options


def _parse_meta(path: Path, text: str, not_ours: DepthnavError) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except ValueError:
        raise not_ours from None
    if not isinstance(meta, dict) or meta.get("format") != META_FORMAT:
        raise not_ours
    if meta.get("version") != META_VERSION or "generation" not in meta:
        raise DepthnavError(f"{path} has model format version {meta.get('version')}, this depthnav reads "
                            f"{META_VERSION} (it carries the training embodiment); export it again with "
                            "`depthnav export`")
    try:
        model_embodiment(meta)
    except ConfigError as exc:
        raise DepthnavError(f"{path} carries a generation config this depthnav cannot read ({exc}); "
                            "export it again with `depthnav export`") from None
    return meta
