"""The solid array every obstacle is made of: its columns, its kind codes and the helpers the
rest of :mod:`depthnav.objects` shares.

A solid is one row of a float64 array of shape (n, 8) whose columns are :data:`SOLID_COLUMNS`,
in the world frame (x, y on the floor, z up), metres and radians: an upright cylinder
(:data:`CYLINDER`, radius half_a) or an upright box turned by yaw (:data:`BOX`, half-lengths
half_a and half_b), from z_bottom to z_top.
"""

from __future__ import annotations

import math

import numpy as np

SOLID_COLUMNS = ("kind", "x", "y", "z_bottom", "z_top", "half_a", "half_b", "yaw")
"""Column names of a solid array: kind code, then metres (x to half_b) and radians (yaw)."""

CYLINDER = 0
"""Solid kind code of an upright cylinder (radius in half_a)."""
BOX = 1
"""Solid kind code of an upright box (half-lengths in half_a, half_b; turned by yaw)."""

KIND, X, Y, Z_BOTTOM, Z_TOP, HALF_A, HALF_B, YAW = range(8)
"""Column indices of a solid array, in the order of SOLID_COLUMNS."""


def as_solids(solids: np.ndarray) -> np.ndarray:
    """Solids as a float64 (n, 8) array (one row may be given as (8,))."""
    out = np.asarray(solids, dtype=np.float64)
    if out.ndim == 1:
        out = out[None]
    assert out.ndim == 2 and out.shape[1] == len(SOLID_COLUMNS), out.shape
    return out


def object_centre(solids: np.ndarray) -> np.ndarray:
    """The (x, y) centre an object is placed by: the first solid's for one solid, the mean of
    the solids' centres for several. (2,), metres."""
    if len(solids) == 1:
        return solids[0, [X, Y]].copy()
    return solids[:, [X, Y]].mean(axis=0)


def box_corners(solid: np.ndarray) -> np.ndarray:
    """(4, 2) corners of a box solid's footprint, counter-clockwise, metres."""
    c, s = math.cos(solid[YAW]), math.sin(solid[YAW])
    a, b = solid[HALF_A], solid[HALF_B]
    local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
    return solid[[X, Y]] + local @ np.array([[c, s], [-s, c]])


def unpad_solids(solids: np.ndarray) -> np.ndarray:
    """Solids without NaN padding rows (a stored mixed scene's unused slots): (k, 8) -> (m, 8)."""
    solids = np.asarray(solids, dtype=np.float64)
    return solids[~np.isnan(solids[:, KIND])]
