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

The package: ``solids`` (the array's columns and kind codes), ``library`` (the kinds, their sizes,
specs and sampler), ``geometry`` (footprints, gaps, bounding circles), ``checker``
(:class:`SolidChecker`) and ``mjcf``. Every public name is re-exported here, so
``from depthnav.objects import box`` and ``objects.wall(...)`` work whichever module holds it.
"""

from depthnav.config.generate import OBJECT_KINDS
from depthnav.objects.checker import SolidChecker
from depthnav.objects.geometry import (bounding_circle, circles_within, footprint_distance, footprint_gap,
                                       footprint_radius, footprints_overlap, in_band)
from depthnav.objects.library import (BOX_HEIGHT, BOX_SIDE, CAN_HEIGHT, CAN_RADIUS, CYLINDER_HEIGHT,
                                      CYLINDER_RADIUS, LOW_HEIGHT, LOW_SIDE, POLE_HEIGHT, POLE_RADIUS,
                                      TABLE_HEIGHT, TABLE_LEG, TABLE_LENGTH, TABLE_TOP, TABLE_WIDTH, WALL_HEIGHT,
                                      WALL_LENGTH, WALL_THICKNESS, box, can, cylinder, from_spec, low, pole,
                                      sample_object, table, wall)
from depthnav.objects.mjcf import mjcf_geoms
from depthnav.objects.solids import (BOX, CYLINDER, HALF_A, HALF_B, KIND, SOLID_COLUMNS, YAW, Z_BOTTOM, Z_TOP, X,
                                     Y, box_corners, unpad_solids)

__all__ = [
    "OBJECT_KINDS", "SolidChecker", "bounding_circle", "circles_within", "footprint_distance", "footprint_gap",
    "footprint_radius", "footprints_overlap", "in_band", "BOX_HEIGHT", "BOX_SIDE", "CAN_HEIGHT", "CAN_RADIUS",
    "CYLINDER_HEIGHT", "CYLINDER_RADIUS", "LOW_HEIGHT", "LOW_SIDE", "POLE_HEIGHT", "POLE_RADIUS", "TABLE_HEIGHT",
    "TABLE_LEG", "TABLE_LENGTH", "TABLE_TOP", "TABLE_WIDTH", "WALL_HEIGHT", "WALL_LENGTH", "WALL_THICKNESS", "box",
    "can", "cylinder", "from_spec", "low", "pole", "sample_object", "table", "wall", "mjcf_geoms", "BOX",
    "CYLINDER", "HALF_A", "HALF_B", "KIND", "SOLID_COLUMNS", "YAW", "Z_BOTTOM", "Z_TOP", "X", "Y", "box_corners",
    "unpad_solids",
]
