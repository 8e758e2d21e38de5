"""Exact floor geometry of objects: footprint distances, gaps and overlaps, height bands and
bounding circles, for cylinders and turned boxes alike (metres)."""

from __future__ import annotations

import math

import numpy as np

from depthnav.objects.kernels import footprint_distances
from depthnav.objects.solids import (CYLINDER, HALF_A, KIND, X, Y, YAW, Z_BOTTOM, Z_TOP, as_solids,
                                     box_corners, object_centre)

def footprint_radius(solids: np.ndarray) -> float:
    """Radius of the smallest circle about the object's centre (the first solid's (x, y) for one
    solid, the mean of the solids' centres for several) that holds every solid's footprint,
    metres. Used to space objects apart when placing them."""
    solids = as_solids(solids)
    centre = object_centre(solids)
    radius = 0.0
    for solid in solids:
        if solid[KIND] == CYLINDER:
            reach = math.hypot(*(solid[[X, Y]] - centre)) + solid[HALF_A]
        else:
            reach = float(np.hypot(*(box_corners(solid) - centre).T).max())
        radius = max(radius, reach)
    return radius


def footprint_distance(solids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Euclidean distance on the floor from each point to each solid's footprint (its circle or
    turned rectangle), 0 inside; the numpy formulas (np.hypot, clipped at 0) term by term in a
    compiled kernel (:func:`depthnav.objects.kernels.footprint_distances`).

    Args:
        solids: (n, 8) solids.
        points: (..., 2) points (x, y), metres.

    Returns:
        (..., n) distances, metres.
    """
    solids = as_solids(solids)
    points = np.asarray(points, dtype=np.float64)
    assert points.shape[-1] == 2, points.shape
    out = np.empty((math.prod(points.shape[:-1]), len(solids)))
    footprint_distances(np.ascontiguousarray(solids), np.ascontiguousarray(points.reshape(-1, 2)), out)
    return out.reshape(points.shape[:-1] + (len(solids),))


def in_band(solids: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """Which solids reach into the open height band (bottom, top), metres: (n,) bool. A solid
    that only touches the band (z_top <= bottom or z_bottom >= top) is outside it."""
    solids = as_solids(solids)
    return (solids[:, Z_TOP] > bottom) & (solids[:, Z_BOTTOM] < top)


def _solid_gap(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two solids' footprints, 0 where they touch or overlap, metres."""
    if p[KIND] == CYLINDER and q[KIND] == CYLINDER:
        return max(math.hypot(p[X] - q[X], p[Y] - q[Y]) - p[HALF_A] - q[HALF_A], 0.0)
    if p[KIND] == CYLINDER or q[KIND] == CYLINDER:
        round_, square = (p, q) if p[KIND] == CYLINDER else (q, p)
        centre = footprint_distance(square, round_[[X, Y]])[0]
        return max(float(centre) - round_[HALF_A], 0.0)
    corners_p, corners_q = box_corners(p), box_corners(q)
    # Separating axes: the two rectangles' edge normals. With none separating they intersect.
    separated = False
    for yaw in (p[YAW], q[YAW]):
        for axis in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
            on_p, on_q = corners_p @ axis, corners_q @ axis
            if on_p.max() < on_q.min() or on_q.max() < on_p.min():
                separated = True
    if not separated:
        return 0.0
    # Disjoint convex polygons are nearest at a corner of one against the other.
    return float(min(footprint_distance(q, corners_p).min(), footprint_distance(p, corners_q).min()))


def footprint_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two objects' footprints on the floor (the nearest pair of their solids),
    0 where they touch or overlap, inf when either has no solids, metres. Exact for every pair of
    cylinders and boxes."""
    a, b = as_solids(a), as_solids(b)
    return min((_solid_gap(p, q) for p in a for q in b), default=math.inf)


def footprints_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two objects' footprints (each (m, 8) solids) come within ``margin`` metres of each
    other: :func:`footprint_gap` <= margin, so touching footprints overlap even with margin 0."""
    return footprint_gap(a, b) <= margin


def bounding_circle(solids: np.ndarray) -> tuple[float, float, float]:
    """(x, y, radius) of a circle holding an object's footprint, metres: about the centre that
    :func:`footprint_radius` measures from (the solid's own for one solid, the mean of the
    solids' centres for several)."""
    solids = as_solids(solids)
    x, y = solids[0, 1:3] if len(solids) == 1 else solids[:, 1:3].mean(axis=0)
    return float(x), float(y), footprint_radius(solids)


def circles_within(a: tuple[float, float, float], b: tuple[float, float, float], margin: float) -> bool:
    """Whether two bounding circles (x, y, radius; metres) come within ``margin`` of each other: a
    cheap test that :func:`footprints_overlap` can only pass when this one does."""
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= a[2] + b[2] + margin
