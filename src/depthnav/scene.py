"""Scenes: random trash-can (or mixed-object) layouts and the MuJoCo model that holds them.

A cans scene is an obstacle array of shape (n_cans, 4) with columns (x, y, radius, height) in
metres, in the robot's start frame (x forward, y left, z up, origin at the base centre on the
floor). It is the whole of a sample's scene: :func:`build_mjcf` turns it (with the robot and
camera config) into the MJCF that was rendered, so every sample can be rebuilt from the file alone.

A mixed scene (``scene.family: mixed``) is a solids array (m, 8) of :mod:`depthnav.objects`
(columns SOLID_COLUMNS) with the (m,) index of the object each solid belongs to; its MJCF is
``world_mjcf(objects.mjcf_geoms(solids), ...)``.

For speed a worker builds one model per dataset and moves the cans per sample with
:func:`place_obstacles` (or, for mixed scenes, moves and resizes the slots of
:func:`build_mixed_model` with :func:`place_solids`); tests check both render exactly like a
model built from the MJCF.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import mujoco
import numpy as np

from depthnav.camera import camera_rotation
from depthnav.config import CameraConfig, RobotConfig, SceneConfig
from depthnav.errors import DepthnavError
from depthnav.objects import (BOX, CYLINDER, KIND, SOLID_COLUMNS, bounding_circle, box, circles_within, cylinder,
                              footprint_distance, footprints_overlap, mjcf_geoms, sample_object, unpad_solids)

OBSTACLE_COLUMNS = ("x", "y", "radius", "height")
"""Column names of an obstacle array, all in metres."""

ROBOT_GROUP = 3
"""MJCF geom group of the robot's own solid: hidden from rendering and ray casting."""

CAN_PREFIX = "can"
"""Geoms of the obstacles are named can0, can1, ..."""

FLOOR_HALF_SIZE = 50.0
"""Half side of the rendered floor plane, metres."""

BOX_SLOT_PREFIX = "mixbox"
"""The box slots of a mixed model are named mixbox0, mixbox1, ..."""
CYLINDER_SLOT_PREFIX = "mixcyl"
"""The cylinder slots of a mixed model are named mixcyl0, mixcyl1, ..."""
PARK_X = 100.0
"""Unused slots wait this far ahead, metres: beyond the far clip plane (20 m) and the floor's edge."""
PARK_HALF = 0.1
"""Half size of a parked slot (each half-length, and a cylinder's radius), metres."""


def sample_obstacles(cfg: SceneConfig, robot: RobotConfig, rng: np.random.Generator) -> np.ndarray:
    """Draw one scene's cans by rejection sampling.

    Centres are uniform in ``x_range`` x ``y_range``; radii and heights uniform in their ranges.
    A can is rejected when its surface comes within ``min_spacing`` of another can or within
    ``robot_clearance`` of the robot's safety-expanded starting footprint.

    Returns:
        (n_cans, 4) float64 array of (x, y, radius, height), metres.

    Raises:
        DepthnavError: when ``max_attempts`` draws cannot place all cans.
    """
    footprint = robot.radius + robot.safety_expansion

    def draw(placed: list[np.ndarray]) -> np.ndarray | None:
        x = rng.uniform(*cfg.x_range)
        y = rng.uniform(*cfg.y_range)
        radius = rng.uniform(*cfg.can_radius)
        height = rng.uniform(*cfg.can_height)
        if math.hypot(x, y) < footprint + radius + cfg.robot_clearance:
            return None
        if any(math.hypot(x - c[0], y - c[1]) < c[2] + radius + cfg.min_spacing for c in placed):
            return None
        return np.array([x, y, radius, height])

    placed = _rejection_sample(cfg.n_cans, cfg.max_attempts, draw, (
        f"cannot place scene.n_cans={cfg.n_cans} cans with scene.min_spacing="
        f"{cfg.min_spacing} m in x {list(cfg.x_range)} m, y {list(cfg.y_range)} m after "
        f"{cfg.max_attempts} draws; lower n_cans or min_spacing, or widen the region"))
    if not placed:
        return np.zeros((0, 4))
    return np.stack(placed)


def _rejection_sample(count: int, max_attempts: int, draw: Callable[[list[Any]], Any],
                      error: str) -> list[Any]:
    """``count`` items, each from the first of ``draw(placed)``'s answers that is not None (a
    rejected draw); DepthnavError(``error``) after ``max_attempts`` draws in all."""
    placed: list[Any] = []
    attempts = 0
    while len(placed) < count:
        attempts += 1
        if attempts > max_attempts:
            raise DepthnavError(error)
        item = draw(placed)
        if item is not None:
            placed.append(item)
    return placed


def sample_solids(cfg: SceneConfig, robot: RobotConfig, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Draw one mixed scene's objects by rejection sampling.

    The count is uniform in [min_objects, max_objects]; each object's centre is uniform in
    ``x_range`` x ``y_range``, its kind uniform over ``kinds`` and its size from
    :func:`depthnav.objects.sample_object`. An object is rejected when its footprint comes within
    ``min_spacing`` of another's (:func:`depthnav.objects.footprints_overlap`) or within
    ``robot_clearance`` of the robot's safety-expanded starting footprint (a circle of radius
    robot.radius + robot.safety_expansion about the origin).

    Returns:
        (m, 8) float64 solids (metres, radians) and (m,) int16 index of the object each solid
        belongs to (0 .. count - 1, objects in drawing order).

    Raises:
        DepthnavError: when ``max_attempts`` draws cannot place all objects.
    """
    footprint = robot.radius + robot.safety_expansion
    count = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    circles: list[tuple[float, float, float]] = []  # each placed object's bounding circle

    def draw(placed: list[np.ndarray]) -> np.ndarray | None:
        x = rng.uniform(*cfg.x_range)
        y = rng.uniform(*cfg.y_range)
        kind = cfg.kinds[int(rng.integers(len(cfg.kinds)))]
        solids = sample_object(kind, x, y, rng)
        if footprint_distance(solids, np.zeros(2)).min() < footprint + cfg.robot_clearance:
            return None
        circle = bounding_circle(solids)
        if any(circles_within(circle, near, cfg.min_spacing)
               and footprints_overlap(solids, other, cfg.min_spacing) for near, other in zip(circles, placed)):
            return None
        circles.append(circle)
        return solids

    placed = _rejection_sample(count, cfg.max_attempts, draw, (
        f"cannot place {count} objects of scene.kinds [{', '.join(cfg.kinds)}] with scene.min_spacing="
        f"{cfg.min_spacing} m in x {list(cfg.x_range)} m, y {list(cfg.y_range)} m after "
        f"{cfg.max_attempts} draws; lower scene.max_objects or min_spacing, or widen the region"))
    if not placed:
        return np.zeros((0, len(SOLID_COLUMNS))), np.zeros(0, dtype=np.int16)
    owner = np.concatenate([np.full(len(p), i, dtype=np.int16) for i, p in enumerate(placed)])
    return np.concatenate(placed), owner


def fovy_degrees(camera: CameraConfig) -> float:
    """MuJoCo's vertical field of view for the camera's fy and image height, degrees."""
    return math.degrees(2.0 * math.atan(camera.height / 2.0 / camera.fy))


def check_gl_intrinsics(camera: CameraConfig) -> None:
    """MuJoCo's GL camera is a centred pinhole with square pixels; refuse anything else."""
    centred = (abs(camera.cx - (camera.width - 1) / 2) < 1e-6
               and abs(camera.cy - (camera.height - 1) / 2) < 1e-6)
    if abs(camera.fx - camera.fy) > 1e-6 or not centred:
        raise DepthnavError("the gl renderer needs fx == fy and the principal point at the image "
                            "centre ((width-1)/2, (height-1)/2); fix camera.* or use --renderer analytic (or raycast)")


def camera_axes(camera: CameraConfig) -> str:
    """MJCF ``xyaxes`` of the depth camera: its image's right and up directions in the robot
    frame, (0, -1, 0) and (0, 0, 1) turned by the camera's tilt (:func:`camera_rotation`)."""
    if camera.level:
        return "0 -1 0 0 0 1"
    rot = camera_rotation(camera)
    right, up = rot @ np.array([0.0, -1.0, 0.0]), rot @ np.array([0.0, 0.0, 1.0])
    return " ".join(repr(float(v)) for v in (*right, *up))


def build_mjcf(obstacles: np.ndarray, robot: RobotConfig, camera: CameraConfig) -> str:
    """The MJCF of one scene: floor, cans, and the robot with its depth camera at the origin.

    Args:
        obstacles: (n, 4) array of (x, y, radius, height), metres.

    Returns:
        MJCF XML text. The robot's solid is in geom group ROBOT_GROUP (not rendered); the camera
        is named ``depth`` and looks along +x.
    """
    cans = "\n".join(
        f'    <geom name="{CAN_PREFIX}{i}" type="cylinder" size="{r!r} {h / 2!r}" '
        f'pos="{x!r} {y!r} {h / 2!r}" rgba="0.3 0.5 0.3 1"/>'
        for i, (x, y, r, h) in enumerate(np.asarray(obstacles, dtype=float).tolist()))
    return world_mjcf(cans, robot, camera)


def world_mjcf(geoms: str, robot: RobotConfig, camera: CameraConfig, name: str = "depthnav_scene") -> str:
    """The MJCF of a world: floor, the given ``<geom>`` lines, and the robot with its depth camera
    at the origin (moved by its mocap body)."""
    extent = 10.0  # pins MuJoCo's clip planes: znear = 0.05 m, zfar = 20 m
    return f"""<mujoco model="{name}">
  <statistic extent="{extent}" center="0 0 0"/>
  <visual>
    <map znear="{0.05 / extent}" zfar="{20.0 / extent}"/>
    <quality offsamples="0"/>
    <global offwidth="{camera.width}" offheight="{camera.height}"/>
  </visual>
  <worldbody>
    <light pos="0 0 5" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="{FLOOR_HALF_SIZE} {FLOOR_HALF_SIZE} 0.1" rgba="0.8 0.8 0.8 1"/>
{geoms}
    <body name="robot" mocap="true">
      <geom name="robot" type="cylinder" size="{robot.radius!r} {robot.height / 2!r}"
            pos="0 0 {robot.height / 2!r}" group="{ROBOT_GROUP}" contype="0" conaffinity="0"/>
      <camera name="depth" pos="{camera.mount_x!r} 0 {camera.mount_z!r}" xyaxes="{camera_axes(camera)}"
              fovy="{fovy_degrees(camera)!r}"/>
    </body>
  </worldbody>
</mujoco>
"""


def build_model(obstacles: np.ndarray, robot: RobotConfig, camera: CameraConfig) -> mujoco.MjModel:
    """Compile :func:`build_mjcf` into a model."""
    return mujoco.MjModel.from_xml_string(build_mjcf(obstacles, robot, camera))


def place_obstacles(model: mujoco.MjModel, obstacles: np.ndarray) -> None:
    """Move and resize the cans of a model built for the same number of cans, in place.

    Updates the geom sizes, positions and the bounding volumes that ray casting uses. Call
    ``mujoco.mj_kinematics`` afterwards so the data's geom poses follow.
    """
    for i, (x, y, r, h) in enumerate(np.asarray(obstacles, dtype=float).tolist()):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{CAN_PREFIX}{i}")
        assert gid >= 0, f"model has no geom {CAN_PREFIX}{i}"
        model.geom_size[gid] = (r, h / 2, 0.0)
        model.geom_pos[gid] = (x, y, h / 2)
        model.geom_aabb[gid] = (0.0, 0.0, 0.0, r, r, h / 2)
        model.geom_rbound[gid] = math.hypot(r, h / 2)


def build_mixed_mjcf(robot: RobotConfig, camera: CameraConfig, max_objects: int) -> str:
    """The MJCF of the mixed-scene model: :func:`build_slot_mjcf` with slots for ``max_objects``
    objects, max_objects * SOLIDS_PER_OBJECT boxes and max_objects cylinders."""
    return build_slot_mjcf(robot, camera, SceneConfig.SOLIDS_PER_OBJECT * max_objects, max_objects)


def build_slot_mjcf(robot: RobotConfig, camera: CameraConfig, boxes: int, cylinders: int) -> str:
    """The MJCF of a slot model: floor, robot and camera as in :func:`world_mjcf`, and ``boxes``
    box geoms (BOX_SLOT_PREFIX{i}) and ``cylinders`` cylinder geoms (CYLINDER_SLOT_PREFIX{i}), all
    parked at x = PARK_X. :func:`place_solids` moves and resizes them per sample."""
    side = 2 * PARK_HALF
    parked_boxes = np.tile(box(PARK_X, 0.0, side, side, side), (boxes, 1))
    parked_cylinders = np.tile(cylinder(PARK_X, 0.0, PARK_HALF, side), (cylinders, 1))
    geoms = "\n".join(filter(None, (mjcf_geoms(parked_boxes, BOX_SLOT_PREFIX),
                                      mjcf_geoms(parked_cylinders, CYLINDER_SLOT_PREFIX))))
    return world_mjcf(geoms, robot, camera, name="depthnav_mixed_scene")


def build_mixed_model(robot: RobotConfig, camera: CameraConfig, max_objects: int) -> mujoco.MjModel:
    """Compile :func:`build_mixed_mjcf` into a model."""
    return mujoco.MjModel.from_xml_string(build_mixed_mjcf(robot, camera, max_objects))


def build_slot_model(robot: RobotConfig, camera: CameraConfig, boxes: int, cylinders: int) -> mujoco.MjModel:
    """Compile :func:`build_slot_mjcf` into a model."""
    return mujoco.MjModel.from_xml_string(build_slot_mjcf(robot, camera, boxes, cylinders))


def _slot_ids(model: mujoco.MjModel, prefix: str) -> list[int]:
    """Geom ids of the slots ``{prefix}0``, ``{prefix}1``, ... of a mixed model, in order."""
    ids: list[int] = []
    while (gid := mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{prefix}{len(ids)}")) >= 0:
        ids.append(gid)
    return ids


def place_solids(model: mujoco.MjModel, solids: np.ndarray) -> None:
    """Move and resize the slots of a :func:`build_mixed_model` model to ``solids``, in place.

    The i-th box solid goes to box slot i, the j-th cylinder to cylinder slot j; the slots left
    over are parked as :func:`build_mixed_mjcf` built them. Rows whose kind is NaN (a stored
    scene's padding) are skipped. Updates the geom sizes, positions, orientations (yaw about z;
    the box slots' ``geom_sameframe`` is cleared, else MuJoCo would keep the orientation the
    compiler saw) and the bounding volumes that ray casting uses, with the arithmetic of
    :func:`depthnav.objects.mjcf_geoms`, so the model renders exactly like one compiled from that
    MJCF. Call ``mujoco.mj_kinematics`` afterwards so the data's geom poses follow.

    Args:
        solids: (m, 8) solids, metres and radians; no more boxes or cylinders than slots.
    """
    solids = unpad_solids(np.asarray(solids, dtype=np.float64).reshape(-1, len(SOLID_COLUMNS)))
    side = 2 * PARK_HALF
    parked = {BOX: box(PARK_X, 0.0, side, side, side), CYLINDER: cylinder(PARK_X, 0.0, PARK_HALF, side)}
    for kind, prefix in ((BOX, BOX_SLOT_PREFIX), (CYLINDER, CYLINDER_SLOT_PREFIX)):
        ids = _slot_ids(model, prefix)
        mine = solids[solids[:, KIND] == kind]
        assert len(mine) <= len(ids), f"{len(mine)} solids of kind {kind} for {len(ids)} {prefix} slots"
        slots = np.concatenate([mine, np.tile(parked[kind], (len(ids) - len(mine), 1))])
        if kind == BOX:
            model.geom_sameframe[ids] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        for gid, (_, x, y, z0, z1, a, b, yaw) in zip(ids, slots.tolist()):
            half = (z1 - z0) / 2
            model.geom_pos[gid] = (x, y, (z1 + z0) / 2)
            if kind == BOX:
                model.geom_size[gid] = (a, b, half)
                model.geom_quat[gid] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
                model.geom_aabb[gid] = (0.0, 0.0, 0.0, a, b, half)
                model.geom_rbound[gid] = math.sqrt(a * a + b * b + half * half)
            else:
                model.geom_size[gid] = (a, half, 0.0)
                model.geom_aabb[gid] = (0.0, 0.0, 0.0, a, a, half)
                model.geom_rbound[gid] = math.hypot(a, half)
