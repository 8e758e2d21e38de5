"""The object library: cans, cylinders, poles, boxes, tables, low boxes and walls as solids, their
sizes, building one from a YAML-style spec and drawing a random one of a kind."""

from __future__ import annotations

import inspect
import math
import numbers
from typing import Any, Callable

import numpy as np

from depthnav.config.generate import OBJECT_KINDS
from depthnav.errors import DepthnavError
from depthnav.objects.solids import BOX, CYLINDER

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
