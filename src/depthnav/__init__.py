"""depthnav: simulated depth images and departure-angle labels for learned local planning."""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when it is first imported; headless EGL unless the user chose.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
