"""Scenes: random trash-can layouts and the MuJoCo model that holds them.

A scene is an obstacle array of shape (n_cans, 4) with columns (x, y, radius, height) in metres,
in the robot's start frame (x forward, y left, z up, origin at the base centre on the floor). It is
the whole of a sample's scene: :func:`build_mjcf` turns it (with the robot and camera config) into
the MJCF that was rendered, so every sample can be rebuilt from the file alone.

For speed a worker builds one model per dataset and moves the cans per sample with
:func:`place_obstacles`; a test checks this renders exactly like a model built from the MJCF.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from depthnav.config import CameraConfig, RobotConfig, SceneConfig
from depthnav.errors import DepthnavError

OBSTACLE_COLUMNS = ("x", "y", "radius", "height")
"""Column names of an obstacle array, all in metres."""

ROBOT_GROUP = 3
"""MJCF geom group of the robot's own solid: hidden from rendering and ray casting."""

CAN_PREFIX = "can"
"""Geoms of the obstacles are named can0, can1, ..."""

FLOOR_HALF_SIZE = 50.0
"""Half side of the rendered floor plane, metres."""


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
    placed: list[np.ndarray] = []
    attempts = 0
    while len(placed) < cfg.n_cans:
        attempts += 1
        if attempts > cfg.max_attempts:
            raise DepthnavError(
                f"cannot place scene.n_cans={cfg.n_cans} cans with scene.min_spacing="
                f"{cfg.min_spacing} m in x {list(cfg.x_range)} m, y {list(cfg.y_range)} m after "
                f"{cfg.max_attempts} draws; lower n_cans or min_spacing, or widen the region")
        x = rng.uniform(*cfg.x_range)
        y = rng.uniform(*cfg.y_range)
        radius = rng.uniform(*cfg.can_radius)
        height = rng.uniform(*cfg.can_height)
        if math.hypot(x, y) < footprint + radius + cfg.robot_clearance:
            continue
        if any(math.hypot(x - c[0], y - c[1]) < c[2] + radius + cfg.min_spacing for c in placed):
            continue
        placed.append(np.array([x, y, radius, height]))
    if not placed:
        return np.zeros((0, 4))
    return np.stack(placed)


def fovy_degrees(camera: CameraConfig) -> float:
    """MuJoCo's vertical field of view for the camera's fy and image height, degrees."""
    return math.degrees(2.0 * math.atan(camera.height / 2.0 / camera.fy))


def check_gl_intrinsics(camera: CameraConfig) -> None:
    """MuJoCo's GL camera is a centred pinhole with square pixels; refuse anything else."""
    centred = (abs(camera.cx - (camera.width - 1) / 2) < 1e-6
               and abs(camera.cy - (camera.height - 1) / 2) < 1e-6)
    if abs(camera.fx - camera.fy) > 1e-6 or not centred:
        raise DepthnavError("the gl renderer needs fx == fy and the principal point at the image "
                            "centre ((width-1)/2, (height-1)/2); fix camera.* or use --renderer raycast")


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
      <camera name="depth" pos="{camera.mount_x!r} 0 {camera.mount_z!r}" xyaxes="0 -1 0 0 0 1"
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
