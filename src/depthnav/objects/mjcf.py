"""Solids as MuJoCo MJCF geoms."""

from __future__ import annotations

import math

import numpy as np

from depthnav.objects.solids import CYLINDER, as_solids

def mjcf_geoms(solids: np.ndarray, prefix: str = "obj", rgba: str = "0.55 0.45 0.35 1") -> str:
    """MJCF ``<geom>`` lines for a ``<worldbody>``, one per solid, named ``{prefix}{i}``.

    Cylinders have size "radius half-height", boxes "half_a half_b half-height"; pos is the
    solid's centre (z halfway up) and a box's yaw is a quaternion about z, so the text means the
    same whatever ``<compiler angle>`` says. Numbers are written with repr (exact round trip).

    Returns:
        The lines, joined by newlines (each indented by four spaces).
    """
    lines = []
    for i, (kind, x, y, z0, z1, a, b, yaw) in enumerate(as_solids(solids).tolist()):
        half, mid = (z1 - z0) / 2, (z1 + z0) / 2
        head = f'    <geom name="{prefix}{i}"'
        pos = f'pos="{x!r} {y!r} {mid!r}"'
        if kind == CYLINDER:
            lines.append(f'{head} type="cylinder" size="{a!r} {half!r}" {pos} rgba="{rgba}"/>')
        else:
            quat = f'quat="{math.cos(yaw / 2)!r} 0 0 {math.sin(yaw / 2)!r}"'
            lines.append(f'{head} type="box" size="{a!r} {b!r} {half!r}" {pos} {quat} rgba="{rgba}"/>')
    return "\n".join(lines)
