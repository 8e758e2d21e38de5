"""An occupancy grid of solids on the floor, inflated by the robot's radius: the map the global
planner searches and the line-of-sight test its paths and carrots use.

Solids are the (n, 8) float arrays of :mod:`depthnav.objects` (kind, x, y, z_bottom, z_top,
half_a, half_b, yaw): kind 0 an upright cylinder of radius half_a, kind 1 an upright box of
half-lengths half_a, half_b turned by yaw. Everything is in the world frame, metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from depthnav import objects


@dataclass
class OccupancyGrid:
    """A 2-D occupancy grid: cell [i, j] is the square of side ``resolution`` centred at
    (x0 + (i + 0.5) resolution, y0 + (j + 0.5) resolution)."""

    origin: tuple[float, float]
    """(x0, y0) of cell (0, 0)'s lower corner, metres."""
    resolution: float
    """Cell side, metres."""
    occupied: np.ndarray
    """(nx, ny) bool, True where the robot's centre may not be."""

    @classmethod
    def from_solids(cls, solids: np.ndarray, bounds: tuple[float, float, float, float], resolution: float,
                    inflation: float, band: tuple[float, float] | None = None) -> OccupancyGrid:
        """The grid over ``bounds`` (x_min, x_max, y_min, y_max), metres.

        A cell is occupied when its centre lies within ``inflation`` metres of the footprint of a
        solid reaching into the height band (z_top > bottom and z_bottom < top; None: every
        solid), or within ``inflation`` of the bounds' edge.

        Args:
            solids: (n, 8) solids, world frame.
            resolution: cell side, metres.
            inflation: the robot's checked radius, metres.
            band: (bottom, top) heights the robot occupies, metres.
        """
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
        nx = max(1, math.ceil((x_max - x_min) / resolution - 1e-9))
        ny = max(1, math.ceil((y_max - y_min) / resolution - 1e-9))
        xs = x_min + (np.arange(nx) + 0.5) * resolution
        ys = y_min + (np.arange(ny) + 0.5) * resolution
        occupied = np.zeros((nx, ny), bool)
        occupied |= ((xs - x_min <= inflation) | (x_max - xs <= inflation))[:, None]
        occupied |= ((ys - y_min <= inflation) | (y_max - ys <= inflation))[None, :]
        solids = np.asarray(solids, dtype=float).reshape(-1, 8)
        if band is not None:
            solids = solids[objects.in_band(solids, *band)]
        for solid in solids:
            reach = objects.footprint_radius(solid[None]) + inflation
            x, y = solid[objects.X], solid[objects.Y]
            i0 = max(0, math.floor((x - reach - x_min) / resolution))
            i1 = min(nx, math.ceil((x + reach - x_min) / resolution) + 1)
            j0 = max(0, math.floor((y - reach - y_min) / resolution))
            j1 = min(ny, math.ceil((y + reach - y_min) / resolution) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            px, py = np.meshgrid(xs[i0:i1], ys[j0:j1], indexing="ij")
            near = objects.footprint_distance(solid[None], np.stack([px, py], axis=-1))[..., 0] <= inflation
            occupied[i0:i1, j0:j1] |= near
        return cls((x_min, y_min), float(resolution), occupied)

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) int cell indices of points (..., 2), metres (may lie outside the grid)."""
        xy = np.asarray(xy, dtype=float)
        return np.floor((xy - np.asarray(self.origin)) / self.resolution).astype(int)

    def cell(self, xy: np.ndarray) -> tuple[int, int]:
        """(i, j) of the cell holding the point ``xy`` (x, y), metres."""
        i, j = self.cells(np.asarray(xy, dtype=float).reshape(2))
        return int(i), int(j)

    def free(self, xy: np.ndarray) -> np.ndarray:
        """(...,) bool for points (..., 2): inside the grid and in a free cell."""
        ij = self.cells(xy)
        nx, ny = self.occupied.shape
        inside = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        out = np.zeros(ij.shape[:-1], bool)
        out[inside] = ~self.occupied[ij[..., 0][inside], ij[..., 1][inside]]
        return out

    def is_free(self, xy: np.ndarray) -> bool:
        """Whether the point ``xy`` (x, y), metres, lies in a free cell of the grid."""
        return bool(self.free(np.asarray(xy, dtype=float).reshape(2)))

    def centre(self, i: int, j: int) -> tuple[float, float]:
        """(x, y) of cell (i, j)'s centre, metres."""
        return (self.origin[0] + (i + 0.5) * self.resolution, self.origin[1] + (j + 0.5) * self.resolution)


def segments_free(grid: OccupancyGrid, a: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(M,) bool: whether the segment from ``a`` (2,) to each of ``ends`` (M, 2) stays in free
    cells, sampled at least every resolution / 2."""
    longest = float(np.linalg.norm(ends - a, axis=1).max(initial=0.0))
    n = math.ceil(longest / (grid.resolution / 2)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    points = a + t[None, :, None] * (ends - a)[:, None, :]
    return grid.free(points).all(axis=1)
