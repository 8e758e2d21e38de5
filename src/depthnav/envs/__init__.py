"""Gymnasium environments of every depthnav world (the ``depthnav[gym]`` extra).

Importing this package registers, with the robot, camera, noise and knowledge settings of
`depthnav navigate` (keywords of :class:`~depthnav.envs.env.DepthnavEnv`):

- ``depthnav/Forest-v0``: the paper's barrel forest (``barrels=``);
- ``depthnav/SectorSparse-v0`` and ``depthnav/SectorDense-v0``: the Sector Worlds A and B;
- ``depthnav/World-v0``: a YAML world file (``world="configs/worlds/indoor.yaml"``).

:class:`PlannerPolicy` drives them with depthnav's planners (navigate's episodes exactly), and
:class:`FiniteDepth` gives learners a finite image.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # the extra is not installed
    raise ImportError("depthnav.envs needs Gymnasium: pip install 'depthnav[gym]'") from None

from depthnav.envs.config import EnvConfig, RewardConfig
from depthnav.envs.env import DepthnavEnv
from depthnav.envs.policy import PlannerPolicy
from depthnav.envs.registration import ENTRY_POINTS, ENV_IDS
from depthnav.envs.wrappers import FiniteDepth


def _register() -> None:
    for env_id, function in ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=f"depthnav.envs.registration:{function}")


_register()

__all__ = ["ENV_IDS", "DepthnavEnv", "EnvConfig", "FiniteDepth", "PlannerPolicy", "RewardConfig"]
