"""The environment ids' entry points: each built-in world's id drives that world (a ``world=``
keyword is refused there), and ``depthnav/World-v0`` drives the YAML world file ``world=`` names."""

from __future__ import annotations

import inspect
from typing import Any

from depthnav.envs.env import DepthnavEnv
from depthnav.errors import DepthnavError

ENV_IDS = {"depthnav/Forest-v0": "forest", "depthnav/SectorSparse-v0": "sector_sparse",
           "depthnav/SectorDense-v0": "sector_dense", "depthnav/World-v0": None}
"""Every environment id and the world it drives (None: the ``world=`` keyword's file)."""
ENTRY_POINTS = {"depthnav/Forest-v0": "forest_env", "depthnav/SectorSparse-v0": "sector_sparse_env",
                "depthnav/SectorDense-v0": "sector_dense_env", "depthnav/World-v0": "world_file_env"}


KEYWORDS = tuple(inspect.signature(DepthnavEnv).parameters)
"""The keywords every id takes (:class:`~depthnav.envs.env.DepthnavEnv`'s)."""


def _check_keywords(env_id: str, kwargs: dict[str, Any]) -> None:
    unknown = sorted(set(kwargs) - set(KEYWORDS))
    if unknown:
        raise DepthnavError(f"{env_id} takes no keyword {unknown[0]!r}; its keywords are {', '.join(KEYWORDS)}")


def _built_in(env_id: str, kwargs: dict[str, Any]) -> DepthnavEnv:
    _check_keywords(env_id, kwargs)
    if "world" in kwargs:
        raise DepthnavError(f"{env_id} drives {ENV_IDS[env_id]}; for a world file use depthnav/World-v0 with "
                            f"world=FILE.yaml (or the id of the other world: {', '.join(ENV_IDS)})")
    return DepthnavEnv(world=ENV_IDS[env_id], **kwargs)  # type: ignore[arg-type]


def forest_env(**kwargs: Any) -> DepthnavEnv:
    return _built_in("depthnav/Forest-v0", kwargs)


def sector_sparse_env(**kwargs: Any) -> DepthnavEnv:
    return _built_in("depthnav/SectorSparse-v0", kwargs)


def sector_dense_env(**kwargs: Any) -> DepthnavEnv:
    return _built_in("depthnav/SectorDense-v0", kwargs)


def world_file_env(world: str | None = None, **kwargs: Any) -> DepthnavEnv:
    """A YAML world file's environment (``world=`` is required)."""
    _check_keywords("depthnav/World-v0", kwargs)
    if world is None or not str(world).lower().endswith((".yaml", ".yml")):
        raise DepthnavError(f"depthnav/World-v0 drives a YAML world file: pass world=FILE.yaml (e.g. "
                            f"configs/worlds/indoor.yaml); got world={world!r}")
    return DepthnavEnv(world=str(world), **kwargs)
