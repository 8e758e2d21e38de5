"""Initial AlexNet weights: torchvision's ImageNet weights from the torch hub cache (downloaded
when online), none, or a state-dict file; every failure is one clear line."""

from __future__ import annotations

import contextlib
import io
import urllib.error
from pathlib import Path

import torch

from depthnav.errors import DepthnavError
from depthnav.paths import require_input_file

IMAGENET_FILE = "alexnet-owt-7be5be79.pth"
IMAGENET_URL = "https://download.pytorch.org/models/" + IMAGENET_FILE
REQUIRED_KEYS = ("features.0.weight", "classifier.1.weight", "classifier.4.weight")


def imagenet_cache_path() -> Path:
    """Where torchvision keeps the ImageNet AlexNet weights ($TORCH_HOME/hub/checkpoints)."""
    return Path(torch.hub.get_dir()) / "checkpoints" / IMAGENET_FILE


def load_alexnet_weights(spec: str) -> dict[str, torch.Tensor] | None:
    """The torchvision-format AlexNet state dict named by ``spec`` (imagenet | none | PATH)."""
    if spec == "none":
        return None
    if spec == "imagenet":
        path = imagenet_cache_path()
        if not path.is_file():
            try:
                with contextlib.redirect_stderr(io.StringIO()):  # keep the failure to one line
                    torch.hub.load_state_dict_from_url(IMAGENET_URL, progress=False, check_hash=True,
                                                       map_location="cpu")
            except (urllib.error.URLError, OSError, RuntimeError) as exc:
                reason = str(getattr(exc, "reason", exc)).splitlines()[0][:80]
                raise DepthnavError(
                    f"the ImageNet AlexNet weights are not at {path} and cannot be downloaded "
                    f"({reason}); fetch {IMAGENET_URL} into {path.parent} (or set TORCH_HOME), or "
                    "pass --weights none (random init) or --weights FILE") from None
    else:
        path = require_input_file(Path(spec), "weights file", "pass an AlexNet state-dict file, "
                                  "--weights imagenet or --weights none")
    return _read_state_dict(path)


def _read_state_dict(path: Path) -> dict[str, torch.Tensor]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for damaged files
        raise DepthnavError(f"weights file {path} is corrupt or truncated "
                            f"({type(exc).__name__}); replace it (delete it to re-download)") from None
    if not isinstance(state, dict) or any(k not in state for k in REQUIRED_KEYS):
        raise DepthnavError(f"weights file {path} is not a torchvision AlexNet state dict; pass "
                            "one saved from torchvision.models.alexnet(), or --weights none")
    return state
