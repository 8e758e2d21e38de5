"""The obstacle library of the navigation worlds: cans, cylinders, poles, boxes, tables, low boxes
and walls, their exact collision geometry, and their MJCF.

Every obstacle is a stack of "solids": the rows of a float64 array of shape (n, 8) whose columns
are :data:`SOLID_COLUMNS`, in the world frame (x, y on the floor, z up), metres and radians:

- kind :data:`CYLINDER`: an upright cylinder centred at (x, y) of radius half_a (half_b is 0),
  from z_bottom to z_top; yaw is 0.
- kind :data:`BOX`: an upright box centred at (x, y) with half-lengths half_a along its own x axis
  and half_b along its own y axis, turned by yaw about z, from z_bottom to z_top.

An object is one such array (a table is five solids: four legs and the top); a world's obstacles
are the objects' arrays stacked. The robot is checked as an upright cylinder, as in
:mod:`depthnav.collision`; :class:`SolidChecker` has :class:`depthnav.collision.WorldChecker`'s
semantics and gives identical answers for cylinders standing on the floor.
"""

from __future__ import annotations

import inspect
import math
import numbers
from typing import Any, Callable

import numpy as np

from depthnav.errors import DepthnavError

SOLID_COLUMNS = ("kind", "x", "y", "z_bottom", "z_top", "half_a", "half_b", "yaw")
"""Column names of a solid array: kind code, then metres (x to half_b) and radians (yaw)."""

CYLINDER = 0
"""Solid kind code of an upright cylinder (radius in half_a)."""
BOX = 1
"""Solid kind code of an upright box (half-lengths in half_a, half_b; turned by yaw)."""

KIND, X, Y, Z_BOTTOM, Z_TOP, HALF_A, HALF_B, YAW = range(8)
"""Column indices of a solid array, in the order of SOLID_COLUMNS."""

OBJECT_KINDS = ("can", "cylinder", "pole", "box", "table", "low", "wall")
"""The object kinds that :func:`from_spec` builds and :func:`sample_object` draws."""

CAN_RADIUS = 0.229
"""Radius of the training set's trash can, metres."""
CAN_HEIGHT = 0.737
"""Height of the training set's trash can, metres."""

POLE_RADIUS = (0.02, 0.05)
"""Range of a sampled pole's radius, metres."""
POLE_HEIGHT = (1.0, 2.0)
"""Range of a sampled pole's height, metres."""
CYLINDER_RADIUS = (0.1, 0.35)
"""Range of a sampled cylinder's radius, metres."""
CYLINDER_HEIGHT = (0.5, 1.0)
"""Range of a sampled cylinder's height, metres."""
BOX_SIDE = (0.3, 1.0)
"""Range of a sampled box's length and width (each drawn on its own), metres."""
BOX_HEIGHT = (0.4, 1.0)
"""Range of a sampled box's height, metres."""
TABLE_LENGTH = (0.8, 1.4)
"""Range of a sampled table's length, metres."""
TABLE_WIDTH = (0.5, 0.9)
"""Range of a sampled table's width, metres."""
TABLE_HEIGHT = (0.40, 0.46)
"""Range of a sampled table's height, metres: its top (0.36 to 0.46 m with TABLE_TOP) lies
between the depth camera (0.297 m) and the robot's top (0.48 m), an overhang the robot can hit."""
TABLE_LEG = 0.05
"""Side of a table's square legs, metres."""
TABLE_TOP = 0.04
"""Thickness of a table's top slab, metres."""
LOW_SIDE = (0.3, 0.8)
"""Range of a sampled low box's length and width (each drawn on its own), metres."""
LOW_HEIGHT = (0.05, 0.12)
"""Range of a sampled low box's height, metres: above the robot's 0.03 m floor tolerance, so it
collides, yet below the depth camera's view when near (the camera, 0.297 m high looking level
with about 23 degrees of half vertical field of view, first sees the floor 0.70 m ahead)."""
WALL_LENGTH = (1.0, 3.0)
"""Range of a sampled wall's length, metres (the direction is uniform)."""
WALL_THICKNESS = 0.1
"""Thickness of a wall, metres."""
WALL_HEIGHT = 1.0
"""Height of a wall, metres."""


# --- constructors -----------------------------------------------------------------------------

def cylinder(x: float, y: float, radius: float, height: float, z_bottom: float = 0.0) -> np.ndarray:
    """An upright cylinder of ``radius`` centred at (x, y), from z_bottom to z_bottom + height.

    Returns:
        (1, 8) solids, metres.
    """
    assert radius > 0 and height > 0, (radius, height)
    return np.array([[CYLINDER, x, y, z_bottom, z_bottom + height, radius, 0.0, 0.0]], dtype=np.float64)


def can(x: float, y: float) -> np.ndarray:
    """The training set's trash can (radius CAN_RADIUS, height CAN_HEIGHT) at (x, y): (1, 8)."""
    return cylinder(x, y, CAN_RADIUS, CAN_HEIGHT)


def pole(x: float, y: float, radius: float = 0.03, height: float = 1.5) -> np.ndarray:
    """A thin upright pole at (x, y), metres: (1, 8)."""
    return cylinder(x, y, radius, height)


def box(x: float, y: float, length: float, width: float, height: float, yaw: float = 0.0,
        z_bottom: float = 0.0) -> np.ndarray:
    """An upright box centred at (x, y), ``length`` along its own x axis and ``width`` along its own
    y axis, turned by ``yaw`` (radians) about z, from z_bottom to z_bottom + height.

    Returns:
        (1, 8) solids, metres.
    """
    assert length > 0 and width > 0 and height > 0, (length, width, height)
    return np.array([[BOX, x, y, z_bottom, z_bottom + height, length / 2, width / 2, yaw]],
                    dtype=np.float64)


def table(x: float, y: float, length: float, width: float, height: float, yaw: float = 0.0,
          leg: float = TABLE_LEG, top: float = TABLE_TOP) -> np.ndarray:
    """A table centred at (x, y): four square legs of side ``leg`` in the corners (inset by leg / 2)
    from the floor to height - top, and the top slab (length x width) from height - top to height.
    ``length`` runs along the table's own x axis, turned by ``yaw`` (radians).

    A top whose underside is below the robot's top (0.48 m) is an overhang: the robot hits it with
    its upper part while passing between the legs.

    Returns:
        (5, 8) solids (the legs, then the top), metres.
    """
    assert 0 < top < height and 0 < leg and 2 * leg <= min(length, width), (height, top, leg)
    c, s = math.cos(yaw), math.sin(yaw)
    ax, ay = (length - leg) / 2, (width - leg) / 2
    under = height - top
    legs = [box(x + c * u - s * v, y + s * u + c * v, leg, leg, under, yaw)
            for u, v in ((ax, ay), (-ax, ay), (-ax, -ay), (ax, -ay))]
    return np.concatenate(legs + [box(x, y, length, width, top, yaw, z_bottom=under)])


def low(x: float, y: float, length: float, width: float, height: float = 0.08,
        yaw: float = 0.0) -> np.ndarray:
    """A low box on the floor (a step, a door sill, a toppled sign): below the depth camera's
    view when near (see LOW_HEIGHT). Metres and radians; (1, 8)."""
    return box(x, y, length, width, height, yaw)


def wall(x0: float, y0: float, x1: float, y1: float, thickness: float = WALL_THICKNESS,
         height: float = WALL_HEIGHT) -> np.ndarray:
    """A wall from (x0, y0) to (x1, y1): a box centred at the midpoint, as long as the distance,
    ``thickness`` across, turned to the direction. Metres; (1, 8)."""
    length = math.hypot(x1 - x0, y1 - y0)
    assert length > 0, "a wall's end points must differ"
    return box((x0 + x1) / 2, (y0 + y1) / 2, length, thickness, height,
               yaw=math.atan2(y1 - y0, x1 - x0))


_CONSTRUCTORS: dict[str, Callable[..., np.ndarray]] = {
    "can": can, "cylinder": cylinder, "pole": pole, "box": box, "table": table, "low": low,
    "wall": wall}

_SIZE_KEYS = frozenset({"radius", "height", "length", "width", "thickness", "leg", "top"})
"""Spec keys that must be positive lengths, metres."""
_NON_NEGATIVE_KEYS = frozenset({"z_bottom"})
"""Spec keys that must be non-negative lengths, metres."""
_ANGLE_KEYS = frozenset({"yaw"})
"""Spec keys that are angles, radians (any finite number)."""


def from_spec(spec: dict, where: str = "object") -> np.ndarray:
    """Build one object from a YAML-style mapping.

    The mapping holds ``kind`` (one of OBJECT_KINDS) and the keyword arguments of that kind's
    constructor, e.g. ``{"kind": "box", "x": 3, "y": 1, "length": 0.6, "width": 0.4,
    "height": 0.8, "yaw": 0.3}`` or ``{"kind": "wall", "x0": 0, "y0": 2, "x1": 4, "y1": 2}``.
    Keys left out take the constructor's defaults.

    Args:
        spec: the mapping.
        where: names the object in error messages, e.g. "world.objects[3]".

    Returns:
        (m, 8) solids.

    Raises:
        DepthnavError: for an unknown kind or key, a missing key, a value that is not a finite
            number, a size that is not positive, or sizes that do not fit together.
    """
    if not isinstance(spec, dict):
        raise DepthnavError(f"{where}: must be a mapping with a kind key (e.g. kind: box); "
                            f"got {type(spec).__name__}")
    kinds = ", ".join(OBJECT_KINDS)
    if "kind" not in spec:
        raise DepthnavError(f"{where}: missing key kind; add kind: one of {kinds}")
    kind = spec["kind"]
    if not isinstance(kind, str) or kind not in _CONSTRUCTORS:
        raise DepthnavError(f"{where}: unknown kind {kind!r}; use one of {kinds}")
    where = f"{where} ({kind})"
    constructor = _CONSTRUCTORS[kind]
    params = inspect.signature(constructor).parameters
    for key in spec:
        if key != "kind" and key not in params:
            raise DepthnavError(f"{where}: unknown key {key!r}; use {', '.join(['kind', *params])}")
    args: dict[str, float] = {}
    for key, param in params.items():
        if key not in spec:
            if param.default is inspect.Parameter.empty:
                raise DepthnavError(f"{where}: missing key {key}; add {key}: {_unit(key)}")
            continue
        args[key] = _number(spec[key], key, where)
    if kind == "table":
        height = args["height"]
        top = args.get("top", params["top"].default)
        leg = args.get("leg", params["leg"].default)
        if top >= height:
            raise DepthnavError(f"{where}: top ({top}) must be thinner than height ({height}); "
                                "lower top or raise height")
        if 2 * leg > min(args["length"], args["width"]):
            raise DepthnavError(f"{where}: leg ({leg}) must be at most half of length and width; "
                                "lower leg or enlarge the table")
    if kind == "wall" and args["x0"] == args["x1"] and args["y0"] == args["y1"]:
        raise DepthnavError(f"{where}: the end points (x0, y0) and (x1, y1) must differ; "
                            "move one of them")
    return constructor(**args)


def _unit(key: str) -> str:
    """What a spec key's value is, for messages."""
    if key in _SIZE_KEYS:
        return "a positive number of metres"
    if key in _NON_NEGATIVE_KEYS:
        return "a non-negative number of metres"
    if key in _ANGLE_KEYS:
        return "a finite number of radians"
    return "a finite number of metres"


def _number(value: Any, key: str, where: str) -> float:
    """A spec value as a float, checked against its key's unit."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok and key in _SIZE_KEYS:
        ok = value > 0
    elif ok and key in _NON_NEGATIVE_KEYS:
        ok = value >= 0
    if not ok:
        raise DepthnavError(f"{where}: {key} must be {_unit(key)}; got {value!r}")
    return float(value)


def sample_object(kind: str, x: float, y: float, rng: np.random.Generator) -> np.ndarray:
    """A random object of ``kind`` centred at (x, y).

    Sizes are uniform in the module's ranges: boxes BOX_SIDE x BOX_SIDE x BOX_HEIGHT, cylinders
    CYLINDER_RADIUS and CYLINDER_HEIGHT, poles POLE_RADIUS and POLE_HEIGHT, tables TABLE_LENGTH x
    TABLE_WIDTH x TABLE_HEIGHT with TABLE_LEG legs and a TABLE_TOP top, low boxes LOW_SIDE x
    LOW_SIDE x LOW_HEIGHT, walls WALL_LENGTH long (WALL_THICKNESS, WALL_HEIGHT); the can is fixed.
    Boxes, tables, low boxes and walls get a uniform yaw in [-pi, pi).

    Returns:
        (m, 8) solids.

    Raises:
        DepthnavError: for an unknown kind.
    """
    if kind == "can":
        return can(x, y)
    if kind == "cylinder":
        return cylinder(x, y, rng.uniform(*CYLINDER_RADIUS), rng.uniform(*CYLINDER_HEIGHT))
    if kind == "pole":
        return pole(x, y, rng.uniform(*POLE_RADIUS), rng.uniform(*POLE_HEIGHT))
    if kind == "box":
        return box(x, y, rng.uniform(*BOX_SIDE), rng.uniform(*BOX_SIDE), rng.uniform(*BOX_HEIGHT),
                   yaw=rng.uniform(-math.pi, math.pi))
    if kind == "table":
        return table(x, y, rng.uniform(*TABLE_LENGTH), rng.uniform(*TABLE_WIDTH),
                     rng.uniform(*TABLE_HEIGHT), yaw=rng.uniform(-math.pi, math.pi))
    if kind == "low":
        return low(x, y, rng.uniform(*LOW_SIDE), rng.uniform(*LOW_SIDE), rng.uniform(*LOW_HEIGHT),
                   yaw=rng.uniform(-math.pi, math.pi))
    if kind == "wall":
        half = rng.uniform(*WALL_LENGTH) / 2
        yaw = rng.uniform(-math.pi, math.pi)
        dx, dy = half * math.cos(yaw), half * math.sin(yaw)
        return wall(x - dx, y - dy, x + dx, y + dy)
    raise DepthnavError(f"unknown object kind {kind!r}; use one of {', '.join(OBJECT_KINDS)}")


# --- geometry ---------------------------------------------------------------------------------

def _as_solids(solids: np.ndarray) -> np.ndarray:
    """Solids as a float64 (n, 8) array (one row may be given as (8,))."""
    out = np.asarray(solids, dtype=np.float64)
    if out.ndim == 1:
        out = out[None]
    assert out.ndim == 2 and out.shape[1] == len(SOLID_COLUMNS), out.shape
    return out


def _centre(solids: np.ndarray) -> np.ndarray:
    """The (x, y) centre an object is placed by: the first solid's for one solid, the mean of
    the solids' centres for several. (2,), metres."""
    if len(solids) == 1:
        return solids[0, [X, Y]].copy()
    return solids[:, [X, Y]].mean(axis=0)


def _box_corners(solid: np.ndarray) -> np.ndarray:
    """(4, 2) corners of a box solid's footprint, counter-clockwise, metres."""
    c, s = math.cos(solid[YAW]), math.sin(solid[YAW])
    a, b = solid[HALF_A], solid[HALF_B]
    local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
    return solid[[X, Y]] + local @ np.array([[c, s], [-s, c]])


def unpad_solids(solids: np.ndarray) -> np.ndarray:
    """Solids without NaN padding rows (a stored mixed scene's unused slots): (k, 8) -> (m, 8)."""
    solids = np.asarray(solids, dtype=np.float64)
    return solids[~np.isnan(solids[:, KIND])]


def footprint_radius(solids: np.ndarray) -> float:
    """Radius of the smallest circle about the object's centre (the first solid's (x, y) for one
    solid, the mean of the solids' centres for several) that holds every solid's footprint,
    metres. Used to space objects apart when placing them."""
    solids = _as_solids(solids)
    centre = _centre(solids)
    radius = 0.0
    for solid in solids:
        if solid[KIND] == CYLINDER:
            reach = math.hypot(*(solid[[X, Y]] - centre)) + solid[HALF_A]
        else:
            reach = float(np.hypot(*(_box_corners(solid) - centre).T).max())
        radius = max(radius, reach)
    return radius


def footprint_distance(solids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Euclidean distance on the floor from each point to each solid's footprint (its circle or
    turned rectangle), 0 inside.

    Args:
        solids: (n, 8) solids.
        points: (..., 2) points (x, y), metres.

    Returns:
        (..., n) distances, metres.
    """
    solids = _as_solids(solids)
    points = np.asarray(points, dtype=np.float64)
    assert points.shape[-1] == 2, points.shape
    dx = points[..., 0, None] - solids[:, X]
    dy = points[..., 1, None] - solids[:, Y]
    c, s = np.cos(solids[:, YAW]), np.sin(solids[:, YAW])
    qx = np.maximum(np.abs(c * dx + s * dy) - solids[:, HALF_A], 0.0)
    qy = np.maximum(np.abs(c * dy - s * dx) - solids[:, HALF_B], 0.0)
    round_ = np.maximum(np.hypot(dx, dy) - solids[:, HALF_A], 0.0)
    return np.where(solids[:, KIND] == CYLINDER, round_, np.hypot(qx, qy))


def in_band(solids: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """Which solids reach into the open height band (bottom, top), metres: (n,) bool. A solid
    that only touches the band (z_top <= bottom or z_bottom >= top) is outside it."""
    solids = _as_solids(solids)
    return (solids[:, Z_TOP] > bottom) & (solids[:, Z_BOTTOM] < top)


class SolidChecker:
    """Exact checks of the robot's upright cylinder against solids.

    The robot's cylinder has ``radius`` and occupies z in [bottom, top]; at a pose it overlaps a
    solid when the solid reaches into (bottom, top) (:func:`in_band`) and the pose's (x, y) lies
    nearer than ``radius`` to the solid's footprint. These are the semantics of
    :class:`depthnav.collision.WorldChecker`, and for cylinders on the floor the arithmetic is the
    same too (squared centre distance against the squared sum of radii), so the answers are
    identical.
    """

    def __init__(self, radius: float, bottom: float, top: float) -> None:
        """Args:
            radius: the checked radius (the robot's plus the safety expansion), metres.
            bottom, top: the checked height band above the floor, metres.
        """
        assert radius > 0 and bottom < top, (radius, bottom, top)
        self.radius = float(radius)
        self.bottom = float(bottom)
        self.top = float(top)

    def check(self, poses: np.ndarray, solids: np.ndarray) -> np.ndarray:
        """Which poses collide.

        Args:
            poses: (..., 3) poses (x, y, heading), metres and radians (the heading is irrelevant).
            solids: (n, 8) solids.

        Returns:
            (...) bool, True where the robot's cylinder overlaps a solid.
        """
        poses = np.asarray(poses, dtype=np.float64)
        assert poses.shape[-1] == 3, poses.shape
        px = np.ascontiguousarray(poses[..., 0])
        py = np.ascontiguousarray(poses[..., 1])
        hit = np.zeros(px.shape, dtype=bool)
        solids = _as_solids(solids)
        r2 = self.radius * self.radius
        for kind, x, y, _, _, a, b, yaw in solids[in_band(solids, self.bottom, self.top)].tolist():
            if kind == CYLINDER:
                reach = self.radius + a
                hit |= (px - x) ** 2 + (py - y) ** 2 < reach * reach
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = px - x, py - y
            qx = np.maximum(np.abs(c * dx + s * dy) - a, 0.0)
            qy = np.maximum(np.abs(c * dy - s * dx) - b, 0.0)
            hit |= qx * qx + qy * qy < r2
        return hit


def _solid_gap(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two solids' footprints, 0 where they touch or overlap, metres."""
    if p[KIND] == CYLINDER and q[KIND] == CYLINDER:
        return max(math.hypot(p[X] - q[X], p[Y] - q[Y]) - p[HALF_A] - q[HALF_A], 0.0)
    if p[KIND] == CYLINDER or q[KIND] == CYLINDER:
        round_, square = (p, q) if p[KIND] == CYLINDER else (q, p)
        centre = footprint_distance(square, round_[[X, Y]])[0]
        return max(float(centre) - round_[HALF_A], 0.0)
    corners_p, corners_q = _box_corners(p), _box_corners(q)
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
    a, b = _as_solids(a), _as_solids(b)
    return min((_solid_gap(p, q) for p in a for q in b), default=math.inf)


def footprints_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two objects' footprints (each (m, 8) solids) come within ``margin`` metres of each
    other: :func:`footprint_gap` <= margin, so touching footprints overlap even with margin 0."""
    return footprint_gap(a, b) <= margin


# --- MuJoCo -----------------------------------------------------------------------------------


def bounding_circle(solids: np.ndarray) -> tuple[float, float, float]:
    """(x, y, radius) of a circle holding an object's footprint, metres: about the centre that
    :func:`footprint_radius` measures from (the solid's own for one solid, the mean of the
    solids' centres for several)."""
    solids = _as_solids(solids)
    x, y = solids[0, 1:3] if len(solids) == 1 else solids[:, 1:3].mean(axis=0)
    return float(x), float(y), footprint_radius(solids)


def circles_within(a: tuple[float, float, float], b: tuple[float, float, float], margin: float) -> bool:
    """Whether two bounding circles (x, y, radius; metres) come within ``margin`` of each other: a
    cheap test that :func:`footprints_overlap` can only pass when this one does."""
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= a[2] + b[2] + margin

def mjcf_geoms(solids: np.ndarray, prefix: str = "obj", rgba: str = "0.55 0.45 0.35 1") -> str:
    """MJCF ``<geom>`` lines for a ``<worldbody>``, one per solid, named ``{prefix}{i}``.

    Cylinders have size "radius half-height", boxes "half_a half_b half-height"; pos is the
    solid's centre (z halfway up) and a box's yaw is a quaternion about z, so the text means the
    same whatever ``<compiler angle>`` says. Numbers are written with repr (exact round trip).

    Returns:
        The lines, joined by newlines (each indented by four spaces).
    """
    lines = []
    for i, (kind, x, y, z0, z1, a, b, yaw) in enumerate(_as_solids(solids).tolist()):
        half, mid = (z1 - z0) / 2, (z1 + z0) / 2
        head = f'    <geom name="{prefix}{i}"'
        pos = f'pos="{x!r} {y!r} {mid!r}"'
        if kind == CYLINDER:
            lines.append(f'{head} type="cylinder" size="{a!r} {half!r}" {pos} rgba="{rgba}"/>')
        else:
            quat = f'quat="{math.cos(yaw / 2)!r} 0 0 {math.sin(yaw / 2)!r}"'
            lines.append(f'{head} type="box" size="{a!r} {b!r} {half!r}" {pos} {quat} rgba="{rgba}"/>')
    return "\n".join(lines)
