"""The pieces of a world file, each checked with one line ``FILE:LINE: KEY ...`` naming the
file, the key at fault and its line: numbers and their units, lists, objects given by their spec
(the kinds and keys of :func:`depthnav.objects.from_spec`) or by their exact solids.
"""

from __future__ import annotations

import inspect
import math
import numbers
from pathlib import Path
from typing import Any

import numpy as np

from depthnav import objects
from depthnav.config.loader import did_you_mean, dotted, key_line
from depthnav.errors import DepthnavError

SOLID_ROW = "[kind, x, y, z_bottom, z_top, half_a, half_b, yaw]"
"""A solid's row, metres and radians (:mod:`depthnav.objects`)."""
POSITION_KEYS = frozenset({"x", "y", "x0", "y0", "x1", "y1"})
"""Object spec keys that are positions (any finite number of metres); yaw is an angle, z_bottom a
height from the floor and every other key a size."""
UNITS = {"position": "a finite number of metres", "angle": "a number of radians within [-2pi, 2pi]",
         "floor": "a non-negative number of metres", "size": "a positive number of metres"}
"""What each kind of object spec key must be."""
FULL_TURN = 2 * math.pi
"""Angles (headings, yaws) beyond this magnitude are taken for degrees and refused, radians."""


class Source:
    """A world file as read: its path and data, for one-line errors that name the file, the key
    at fault and that key's line (``FILE:LINE: ...``)."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path, self.data = path, data

    def at(self, keys: tuple[Any, ...], message: str) -> DepthnavError:
        """``FILE:LINE: message``, LINE that of the key or item at the path ``keys``."""
        return DepthnavError(f"{self.path}:{key_line(self.data, keys)}: {message}")

    def bad(self, keys: tuple[Any, ...], message: str) -> DepthnavError:
        """``FILE:LINE: KEY message``, KEY the path ``keys`` as written (``objects[2].radius``)."""
        return self.at(keys, f"{dotted(keys)} {message}")


def real(value: Any) -> bool:
    """A finite number (a bool is not one)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def numbers_list(src: Source, keys: tuple[Any, ...], value: Any, n: int, names: str) -> tuple[float, ...]:
    """A list of ``n`` finite numbers, ``names`` saying which and their units."""
    if not isinstance(value, list) or len(value) != n or not all(real(v) for v in value):
        raise src.bad(keys, f"must be a list of {n} numbers {names}, each finite; got {value!r}")
    return tuple(float(v) for v in value)


def heading(src: Source, keys: tuple[Any, ...], value: float, what: str) -> float:
    """An angle in radians: a magnitude beyond a full turn is taken for degrees and refused."""
    if abs(value) > FULL_TURN:
        raise src.bad(keys, f"{what} {value:g} must be in radians, within [-2pi, 2pi] ({value:g} degrees is "
                            f"{math.radians(value):.4g} rad)")
    return value


def spec_value(src: Source, keys: tuple[Any, ...], value: Any) -> float:
    """An object spec's number, by the unit of its key (the last of ``keys``)."""
    key = keys[-1]
    what = ("position" if key in POSITION_KEYS else "angle" if key == "yaw" else
            "floor" if key == "z_bottom" else "size")
    ok = real(value) and (what == "position" or (what == "angle" and abs(value) <= FULL_TURN)
                           or (what == "floor" and value >= 0) or (what == "size" and value > 0))
    if not ok:
        raise src.bad(keys, f"must be {UNITS[what]}; got {value!r}")
    return float(value)


def as_list(src: Source, keys: tuple[Any, ...], value: Any) -> list[Any]:
    """A list (``key:`` with nothing after it is an empty one)."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise src.bad(keys, f"must be a list (one '- item' a line, or [item, ...]); got {value!r}")
    return value


def raw_solids(src: Source, keys: tuple[Any, ...], value: Any) -> np.ndarray:
    """(m, 8) solids given row by row, each checked."""
    if not isinstance(value, list) or not value:
        raise src.bad(keys, f"must be a non-empty list of {SOLID_ROW} rows; got {value!r}")
    for i, row in enumerate(value):
        kind, _, _, z0, z1, a, b, yaw = numbers_list(src, keys + (i,), row, 8, SOLID_ROW)
        if kind not in (0, 1):
            raise src.bad(keys + (i,), f"needs kind 0 (cylinder) or 1 (box); got {row[0]!r}")
        if not 0 <= z0 < z1:
            raise src.bad(keys + (i,), f"needs 0 <= z_bottom < z_top, metres; got {z0:g} and {z1:g}")
        if not (a > 0 and (kind == 0 or b > 0)):
            raise src.bad(keys + (i,), f"needs positive sizes half_a{' and half_b' if kind else ''}, metres; "
                                       f"got {a:g}, {b:g}")
        heading(src, keys + (i,), yaw, "yaw")
    return np.array(value, dtype=float)


def built(src: Source, keys: tuple[Any, ...], spec: dict[str, Any], kind: str,
           fixed: dict[str, float]) -> np.ndarray:
    """An object of ``kind`` from its keyword spec (without its kind), every key checked for its
    name, type and unit first; ``fixed``: defaults the file sets (a wall's thickness and height)."""
    params = inspect.signature(getattr(objects, kind)).parameters
    label = f"{dotted(keys)} ({kind})"
    for key, value in spec.items():
        if key not in params:
            raise src.at(keys + (key,), f"unknown key {key!r} in {label}{did_you_mean(key, params)}; use "
                                        f"{', '.join(params if kind == 'wall' else ['kind', *params])}")
        spec_value(src, keys + (key,), value)
    missing = [k for k, p in params.items() if p.default is inspect.Parameter.empty and k not in spec]
    if missing:
        unit = UNITS["position" if missing[0] in POSITION_KEYS else "size"]
        raise src.bad(keys, f"({kind}) needs {missing[0]}: {unit}")
    return objects.from_spec({"kind": kind, **fixed, **spec}, f"{src.path}:{key_line(src.data, keys)}: {dotted(keys)}")


def object_spec(src: Source, keys: tuple[Any, ...], spec: Any) -> tuple[np.ndarray, str]:
    """One object (its solids and kind) from its spec or its exact solids."""
    kinds = ", ".join(objects.OBJECT_KINDS)
    if not isinstance(spec, dict):
        raise src.bad(keys, f"must be a mapping with a kind, e.g. {{kind: box, x: 1, y: 1, length: 0.6, width: 0.4, "
                            f"height: 0.8}}; got {spec!r}")
    kind = spec.get("kind")
    if "solids" in spec:
        odd = [k for k in spec if k not in ("kind", "solids")] + ([] if kind in objects.OBJECT_KINDS else ["kind"])
        if odd:
            raise src.at(keys + (odd[0],), f"{dotted(keys)}: an object given by its solids is {{kind: <one of "
                                           f"{kinds}>, solids: [[...], ...]}}; got {odd[0]} {spec.get(odd[0])!r}")
        return raw_solids(src, keys + ("solids",), spec["solids"]), str(kind)
    if "kind" not in spec:
        raise src.bad(keys, f"needs a kind: one of {kinds}")
    if not isinstance(kind, str) or kind not in objects.OBJECT_KINDS:
        hint = did_you_mean(kind, objects.OBJECT_KINDS)
        raise src.bad(keys + ("kind",), f"must be one of {kinds}; got {kind!r}{hint}")
    return built(src, keys, {k: v for k, v in spec.items() if k != "kind"}, kind, {}), kind
