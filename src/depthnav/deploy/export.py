"""`depthnav export`: a self-contained model file from a checkpoint, verified after writing.

Formats:
- ``torchscript`` (``.pt``): ``torch.jit.script`` of :class:`DeployedModel`; takes (B, H, W) or
  (B, 1, H, W). TorchScript is deprecated in torch 2.14 and every call prints a FutureWarning;
  depthnav silences them and says so once.
- ``export`` (``.pt2``): ``torch.export`` with a dynamic batch dimension; takes (B, H, W) (a
  program has one input rank), and its own guards name the expected sizes.
- ``onnx`` (``.onnx``): the dynamo ONNX exporter, dynamic batch, (B, H, W); needs the optional
  extra ``depthnav[onnx]`` (onnx, onnxscript, onnxruntime). Compact-family networks are exported
  as their fused graph (:mod:`depthnav.deploy.fused`: batch norm folded, 18 nodes, not 29), the
  fastest batch-1 runtime depthnav has; the parity check below holds it to the unfused model.

Every file carries ``depthnav.json`` metadata (:mod:`depthnav.deploy.modelfile`), the training
data's generation config included. After writing, the eager model, the in-memory converted model and the file
reloaded in a fresh Python process that imports only the runtime (torch, or onnxruntime) are run
on the same held-out images and must agree to 1e-5.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch

from depthnav.config import embodiment_differences
from depthnav.dataset import DEPTH, stored_config
from depthnav.deploy.fused import FusedNet, fusable
from depthnav.deploy.wrapper import DeployedModel
from depthnav.deploy.ood_reference import training_reference
from depthnav.deploy.onnx_digest import DIGEST_KEY, content_digest, onnx_damage
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.paths import OutputLock, prepare_output
from depthnav.deploy.modelfile import META_FILE, LoadedModel, embodiment_metadata, load_model
from depthnav.learn.checkpoint import checkpoint_config, checkpoint_embodiment, load_checkpoint, model_from_checkpoint
from depthnav.provenance import provenance

FORMATS = {"torchscript": ".pt", "export": ".pt2", "onnx": ".onnx"}
TOLERANCE = 1e-5
DEPRECATION_NOTE = ("note: TorchScript is deprecated in torch 2.14; its FutureWarnings are "
                    "silenced here (the file works as before)")

# Run in a fresh interpreter that imports only the runtime: load, predict, save the outputs.
_RELOAD = {
    "torchscript": ("import sys, warnings, torch\nwarnings.simplefilter('ignore', FutureWarning)\n"
                    "m = torch.jit.load(sys.argv[1])\nx = torch.load(sys.argv[2])\n"
                    "with torch.no_grad(): y = m(x)\ntorch.save(y, sys.argv[3])\n"
                    "assert 'depthnav' not in sys.modules\n"),
    "export": ("import sys, torch\nm = torch.export.load(sys.argv[1]).module()\nx = torch.load(sys.argv[2])\n"
               "with torch.no_grad(): y = m(x)\ntorch.save(y, sys.argv[3])\n"
               "assert 'depthnav' not in sys.modules\n"),
    "onnx": ("import sys, numpy as np, onnxruntime as ort\n"
             "s = ort.InferenceSession(sys.argv[1], providers=['CPUExecutionProvider'])\n"
             "x = np.load(sys.argv[2])\ny = s.run(None, {s.get_inputs()[0].name: x})[0]\n"
             "np.save(sys.argv[3], y)\nassert 'depthnav' not in sys.modules and 'torch' not in sys.modules\n"),
}


@dataclass
class ExportResult:
    out: Path
    format: str
    samples: int
    max_diff_scripted: float
    max_diff_reloaded: float
    source: str
    """Where the verification images came from."""
    ood: str = ""
    """What the out-of-distribution reference was calibrated on (or why there is none)."""


def metadata(ckpt: dict[str, Any], fmt: str) -> dict[str, Any]:
    """What travels inside the model file (the keys are listed in the README's "Model files")."""
    cfg = checkpoint_config(ckpt)
    meta = embodiment_metadata(checkpoint_embodiment(ckpt), cfg.head, cfg.arch)
    h, w = meta["image_size"]
    meta.update({
        "file_format": fmt, "labels": cfg.labels, "schema_version": int(ckpt["dataset"]["schema_version"]),
        "training_metrics": ckpt["metrics"], "config": ckpt["config"], "dataset": ckpt["dataset"],
        "checkpoint_epoch": int(ckpt["epoch"]), "training_provenance": ckpt["provenance"],
        "provenance": provenance(torch=str(torch.__version__)),
        "input": (f"float32 metres, NaN allowed, shaped (B, {h}, {w})"
                  + (f" or (B, 1, {h}, {w})" if fmt == "torchscript" else "")),
    })
    return meta


def verification_images(ckpt: dict[str, Any], data: Path | None, n: int = 8,
                        force: bool = False) -> tuple[torch.Tensor, str]:
    """(n, H, W) held-out depth images: from ``data``, else the run's validation file. Data of
    another embodiment (robot, camera, trajectories, labels) than the checkpoint's is refused unless
    ``force`` (then warned)."""
    if data is not None and not Path(data).exists():
        raise DepthnavError(f"--data {data} does not exist; give a held-out file from `depthnav generate --split test`")
    candidates = [Path(data)] if data is not None else [Path(p) for p in [ckpt.get("val_dataset", {}).get("path", "")] if p]
    for path in candidates:
        if path.is_file() and h5py.is_hdf5(path):
            with h5py.File(path, "r") as f:
                if DEPTH in f and f[DEPTH].shape[1:] == tuple(ckpt["image_size"]):
                    if data is not None and "config" in f.attrs:
                        differ = embodiment_differences(checkpoint_embodiment(ckpt), stored_config(f))
                        if differ:
                            line = (f"--data {path} was generated for another embodiment than the checkpoint "
                                    f"({'; '.join(differ[:4])})")
                            if not force:
                                raise DepthnavError(line + "; give held-out data of the model's own settings, "
                                                    "or pass --force")
                            print(f"warning: {line}; used for the parity check anyway (--force)", file=sys.stderr)
                    images = f[DEPTH][: min(n, f[DEPTH].shape[0])]
                    if np.isinf(images).any():
                        raise DepthnavError(f"--data {path} is damaged: its depth images hold infinite values (no "
                                            "return is NaN); regenerate it with `depthnav generate`")
                    if images.size and np.isfinite(images).mean() < 0.01:
                        print(f"warning: the {len(images)} parity-check images of {path} are almost all "
                              "no-return (NaN): the check compares the model on blank inputs only; give --data "
                              "with scenes in view", file=sys.stderr)
                    return torch.from_numpy(images), str(path)
        if data is not None:
            raise DepthnavError(f"--data {path} is not a dataset with {ckpt['image_size'][1]}x"
                                f"{ckpt['image_size'][0]} depth images; give the held-out file")
    raise DepthnavError("no held-out images to verify the export with: the checkpoint names no "
                        "validation file that still exists; pass --data with a dataset from "
                        "`depthnav generate --split test`")


def _check_out(out: Path, fmt: str, overwrite: bool, checkpoint: Path) -> None:
    if out.suffix != FORMATS[fmt]:
        raise DepthnavError(f"--out {out} should end in {FORMATS[fmt]} for --format {fmt}")
    if out.exists() and Path(checkpoint).exists() and os.path.samefile(out, checkpoint):
        raise DepthnavError(f"--out {out} is the checkpoint itself; writing it would destroy the checkpoint")
    prepare_output(out, overwrite=overwrite)


def export(checkpoint: Path, out: Path, fmt: str = "torchscript", data: Path | None = None,
           overwrite: bool = False, force: bool = False) -> ExportResult:
    """Write ``out`` in ``fmt`` from ``checkpoint`` and verify it (see the module docstring)."""
    if fmt not in FORMATS:
        raise DepthnavError(f"unknown --format {fmt!r}; use one of {', '.join(FORMATS)}")
    out = Path(out)
    _check_out(out, fmt, overwrite, checkpoint)
    if fmt == "onnx":
        _require_onnx()
    ckpt = load_checkpoint(checkpoint)
    wrapper = DeployedModel(model_from_checkpoint(ckpt)).eval()
    images, source = verification_images(ckpt, data, force=force)
    meta_dict = metadata(ckpt, fmt)
    ood, ood_line = training_reference(ckpt)
    if ood is not None:
        meta_dict["ood"] = ood
    meta = json.dumps(meta_dict, default=float)
    _require_space(wrapper, out)
    tmp = out.with_name(out.stem + ".partial" + out.suffix)  # runtimes check the suffix
    existed, written = out.exists(), False
    with OutputLock(out):
        try:
            with torch.no_grad():
                eager = wrapper(images)
                converted = write_model_file(wrapper, images, fmt, tmp, meta)
            reloaded = _reload_in_fresh_process(tmp, fmt, images)
            diff_c = float((converted - eager).abs().max())
            diff_r = float((reloaded - eager).abs().max())
            if not (diff_c <= TOLERANCE and diff_r <= TOLERANCE):
                raise DepthnavError(f"export verification failed: outputs differ by {max(diff_c, diff_r):.2e} "
                                    f"(> {TOLERANCE}); the file was not written")
            os.replace(tmp, out)
            written = True
        except KeyboardInterrupt as exc:
            with interrupts_held():  # a second Ctrl-C must not cut this line short
                if written:
                    raise Interrupted(f"{out} was written and verified just before the interrupt; it is complete",
                                      signal_name(exc)) from None
                raise Interrupted(f"nothing was written{' and ' + str(out) + ' is unchanged' if existed else ''}; "
                                  "rerun the export", signal_name(exc)) from None
        finally:
            tmp.unlink(missing_ok=True)  # a half-written or rejected file never stays
            _external_data(tmp).unlink(missing_ok=True)
    return ExportResult(out, fmt, len(images), diff_c, diff_r, source, ood_line)


def run(checkpoint: Path, out: Path, fmt: str, data: Path | None, overwrite: bool, force: bool = False) -> str:
    """`depthnav export`: write and verify the file; returns the lines to print."""
    r = export(checkpoint, out, fmt, data, overwrite, force)
    lines = [f"wrote {r.out} ({r.format})",
             f"verified on {r.samples} held-out images from {r.source}: eager vs converted max |diff| "
             f"{r.max_diff_scripted:.1e}, eager vs reloaded in a fresh process {r.max_diff_reloaded:.1e} "
             f"(tolerance {TOLERANCE:g})", r.ood]
    if r.format == "torchscript":
        lines.append(DEPRECATION_NOTE)
    return "\n".join(lines)


def write_model_file(wrapper: DeployedModel, images: torch.Tensor, fmt: str, path: Path, meta: str) -> torch.Tensor:
    """Convert ``wrapper`` to ``fmt`` (for ONNX, a compact-family network's fused graph), save it
    to ``path`` with the metadata JSON ``meta``, and return the converted model's outputs on
    ``images`` (B, H, W) metres."""
    if fmt == "torchscript":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            scripted = torch.jit.script(wrapper)
            torch.jit.save(scripted, str(path), _extra_files={META_FILE: meta})
            return scripted(images)
    if fmt == "export":
        from torch.export import Dim

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            program = torch.export.export(wrapper, (images,),
                                          dynamic_shapes={"depth": {0: Dim("batch", min=1, max=65536)}})
        torch.export.save(program, str(path), extra_files={META_FILE: meta})
        return program.module()(images)
    import onnx
    import onnxruntime as ort

    graph = FusedNet(wrapper.net) if fusable(wrapper.net) else wrapper
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(graph, (images,), str(path), input_names=["depth"], output_names=["output"],
                          dynamic_shapes={"depth": {0: torch.export.Dim("batch", min=1, max=65536)}},
                          dynamo=True, verbose=False)
    model = onnx.load(str(path))  # takes in any external weights file the exporter wrote beside it
    entry = model.metadata_props.add()
    entry.key, entry.value = META_FILE, meta
    digest = model.metadata_props.add()  # ONNX has no checksum of its own: ours covers every other byte
    digest.key = DIGEST_KEY  # first: the digest leaves out the entry of this key
    digest.value = content_digest(model.SerializeToString())
    onnx.save(model, str(path))  # one self-contained file
    assert onnx_damage(path) is None, "the digest covers the bytes as saved"
    _external_data(path).unlink(missing_ok=True)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return torch.from_numpy(session.run(None, {"depth": images.numpy()})[0])


def file_model(wrapper: DeployedModel, meta: dict[str, Any], fmt: str, directory: Path,
               threads: int | None = None) -> LoadedModel:
    """``wrapper`` written as a ``fmt`` file in ``directory`` with metadata ``meta``, loaded back
    as navigate and predict load it (``load_model(path, threads)``) and warmed up: what the
    benchmarks time (a user's model file in that runtime)."""
    if fmt == "onnx":
        _require_onnx()
    h, w = meta["image_size"]
    path = directory / f"{meta.get('arch', 'model')}-{meta.get('head', 'head')}{FORMATS[fmt]}"
    with torch.no_grad():
        write_model_file(wrapper, torch.full((2, h, w), 2.0), fmt, path, json.dumps(meta))
    model = load_model(path, threads)
    model.warm_up()
    return model


def _reload_in_fresh_process(path: Path, fmt: str, images: torch.Tensor) -> torch.Tensor:
    with tempfile.TemporaryDirectory() as tmp:
        inp = Path(tmp) / ("x.npy" if fmt == "onnx" else "x.pt")
        res = Path(tmp) / ("y.npy" if fmt == "onnx" else "y.pt")
        if fmt == "onnx":
            np.save(inp, images.numpy())
        else:
            torch.save(images, inp)
        proc = subprocess.run([sys.executable, "-c", _RELOAD[fmt], str(path), str(inp), str(res)],
                              capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise DepthnavError(f"the exported file did not load in a fresh process ({last[:160]})")
        return torch.from_numpy(np.load(res)) if fmt == "onnx" else torch.load(res)


def _external_data(path: Path) -> Path:
    """Where the ONNX exporter puts weights beside a model file."""
    return path.with_name(path.name + ".data")


def _require_space(wrapper: DeployedModel, out: Path) -> None:
    """Refuse before writing when the output's disk cannot hold the file: a full disk during
    torch's own save aborts the whole process instead of raising."""
    size = sum(t.numel() * t.element_size() for t in [*wrapper.parameters(), *wrapper.buffers()])
    need = int(1.5 * size) + (8 << 20)  # the file, its temporary copy's slack and the graph
    free = shutil.disk_usage(out.parent).free
    if free < need:
        raise DepthnavError(f"{out.parent} has {free / 2**20:.0f} MiB free but the model file needs about "
                            f"{need / 2**20:.0f} MiB; free some space or choose another --out")


def _require_onnx() -> None:
    missing = [m for m in ("onnx", "onnxscript", "onnxruntime") if not importable(m)]
    if missing:
        raise DepthnavError(f"--format onnx needs {', '.join(missing)}; install them with "
                            "`pip install 'depthnav[onnx]'` (or pip install onnx onnxscript onnxruntime)")


def importable(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True

