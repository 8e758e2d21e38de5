"""Observation wrappers for learners that need finite inputs (a policy network cannot take
``inf`` or NaN): :class:`FiniteDepth` writes every pixel without a return as the camera's
``max_range`` (a return that far or farther looks the same to the planners' checks: nothing in
the way within the range) and optionally shrinks the image by a min-pool (the nearest return of
each block, so no obstacle is lost)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from depthnav.envs.env import DepthnavEnv
from depthnav.errors import DepthnavError


class FiniteDepth(gymnasium.ObservationWrapper):
    """``depth`` in [0, max_range] metres, min-pooled by ``pool`` x ``pool`` blocks (1: the full
    image; the image's sides must be multiples of ``pool``)."""

    def __init__(self, env: gymnasium.Env, pool: int = 1) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, DepthnavEnv):
            raise DepthnavError(f"FiniteDepth wraps depthnav environments; got {type(base).__name__}")
        cam = base.settings.embodiment.camera
        if not isinstance(pool, int) or pool < 1 or cam.height % pool or cam.width % pool:
            raise DepthnavError(f"pool must be a positive int dividing the image's {cam.height} x {cam.width} "
                                f"pixels (e.g. 1, 2, 4, 5); got {pool!r}")
        self.pool, self.max_range = pool, float(cam.max_range)
        shape = (cam.height // pool, cam.width // pool)
        spaces_ = dict(env.observation_space.spaces)  # type: ignore[attr-defined]
        spaces_["depth"] = spaces.Box(0.0, self.max_range, shape, np.float32)
        self.observation_space = spaces.Dict(spaces_)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        depth = np.asarray(observation["depth"], dtype=np.float32)
        finite = np.where(np.isfinite(depth), np.minimum(depth, self.max_range), self.max_range).astype(np.float32)
        if self.pool > 1:
            h, w = finite.shape
            finite = finite.reshape(h // self.pool, self.pool, w // self.pool, self.pool).min(axis=(1, 3))
        return {**observation, "depth": np.ascontiguousarray(finite)}
