"""The simulated depth sensor: metric z-depth images of a scene, by OpenGL or by ray casting
(MuJoCo's mj_multiRay, or the closed-form :mod:`depthnav.analytic_renderer`).

Every renderer returns (height, width) float32 z-depth in metres (distance along the optical axis,
as a Kinect reports it), with NaN where the sensor returns nothing: no hit, or a hit outside
[min_range, max_range]. The robot's own solid is never seen.
"""

from __future__ import annotations

import math
import os
import warnings
from typing import Callable, Protocol

import mujoco
import numpy as np

from depthnav.analytic_renderer import AnalyticDepthRenderer
from depthnav.camera import pixel_rays
from depthnav.config import CameraConfig, RobotConfig, SceneConfig
from depthnav.config.backdrop import BACKDROP_WALLS
from depthnav.errors import DepthnavError
from depthnav.scene import (ROBOT_GROUP, build_mixed_model, build_model, build_slot_model, check_gl_intrinsics,
                            place_obstacles, place_solids)

RENDERERS = ("gl", "raycast", "analytic")


class DepthRenderer(Protocol):
    """Renders one scene's depth image from the robot at a pose."""

    def render(self, obstacles: np.ndarray | None, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> np.ndarray:
        """(height, width) float32 metres, NaN for no return; pose is the robot's (x, y, heading).
        ``obstacles`` moves the model's obstacles first: (n, 4) cans for a cans model, (m, 8)
        solids (NaN rows skipped) for a mixed one; None renders the model as it is."""
        ...

    def close(self) -> None:
        """Release the renderer's resources (an OpenGL context for gl)."""
        ...


def apply_range(depth: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """Set returns outside [min_range, max_range] (and non-finite ones) to NaN, as float32."""
    out = np.asarray(depth, dtype=np.float32).copy()
    with np.errstate(invalid="ignore"):
        out[~((out >= camera.min_range) & (out <= camera.max_range))] = np.nan
    return out


def _set_robot_pose(model: mujoco.MjModel, data: mujoco.MjData,
                    pose: tuple[float, float, float]) -> None:
    x, y, heading = pose
    data.mocap_pos[0] = (x, y, 0.0)
    data.mocap_quat[0] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


class GLDepthRenderer:
    """MuJoCo's offscreen OpenGL depth renderer (headless EGL or OSMesa via MUJOCO_GL)."""

    def __init__(self, robot: RobotConfig, camera: CameraConfig, n_cans: int,
                 model: mujoco.MjModel | None = None, mixed_objects: int | None = None) -> None:
        """Args:
            n_cans: the cans of the model built when neither ``model`` nor ``mixed_objects`` is given.
            model: render this model instead of building one.
            mixed_objects: build (without ``model``) the mixed model with slots for this many
                objects, and take (m, 8) solids in :meth:`render`.
        """
        check_gl_intrinsics(camera)
        self.camera = camera
        self.model, self.place = _scene_model(robot, camera, n_cans, model, mixed_objects)
        self.data = mujoco.MjData(self.model)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[ROBOT_GROUP] = 0
        backend = os.environ.get("MUJOCO_GL", "")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # GLFW warns before it fails; the error says it all
                self.renderer = mujoco.Renderer(self.model, camera.height, camera.width)
        except Exception as exc:  # MuJoCo raises FatalError, AttributeError or RuntimeError here
            reason = str(exc).split(",")[0].splitlines()[0] if str(exc) else type(exc).__name__
            raise DepthnavError(
                f"OpenGL rendering is unavailable with MUJOCO_GL={backend!r} ({reason[:120]}); "
                "install the EGL or OSMesa libraries (make install does: libegl1, libosmesa6), "
                "set MUJOCO_GL=egl or MUJOCO_GL=osmesa, or use --renderer analytic (or raycast)") from None
        self.renderer.enable_depth_rendering()

    def render(self, obstacles: np.ndarray | None, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> np.ndarray:
        if obstacles is not None:
            self.place(self.model, obstacles)
        _set_robot_pose(self.model, self.data, pose)
        self.renderer.update_scene(self.data, camera="depth", scene_option=self.option)
        return apply_range(self.renderer.render(), self.camera)

    def close(self) -> None:
        self.renderer.close()


class RaycastDepthRenderer:
    """Ray casting with ``mujoco.mj_multiRay``: one ray per pixel, no OpenGL needed."""

    def __init__(self, robot: RobotConfig, camera: CameraConfig, n_cans: int,
                 model: mujoco.MjModel | None = None, mixed_objects: int | None = None) -> None:
        """Args as :class:`GLDepthRenderer`."""
        self.camera = camera
        self.model, self.place = _scene_model(robot, camera, n_cans, model, mixed_objects)
        self.data = mujoco.MjData(self.model)
        self.rays = pixel_rays(camera).reshape(-1, 3)
        self.groups = np.ones(6, dtype=np.uint8)
        self.groups[ROBOT_GROUP] = 0
        self.robot_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "robot")
        n = self.rays.shape[0]
        self.geomid = np.zeros(n, dtype=np.int32)
        self.dist = np.zeros(n, dtype=np.float64)

    def render(self, obstacles: np.ndarray | None, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> np.ndarray:
        if obstacles is not None:
            self.place(self.model, obstacles)
        x, y, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        origin = np.array([x, y, 0.0]) + rot @ np.array([self.camera.mount_x, 0.0, self.camera.mount_z])
        vec = np.ascontiguousarray((self.rays @ rot.T).reshape(-1))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_multiRay(self.model, self.data, origin, vec, self.groups, 1, self.robot_body,
                           self.geomid, self.dist, None, self.rays.shape[0], mujoco.mjMAXVAL)
        # The rays have unit component along the optical axis, so the distance along them is the z-depth.
        depth = np.where(self.geomid >= 0, self.dist, np.nan)
        return apply_range(depth.reshape(self.camera.height, self.camera.width), self.camera)

    def close(self) -> None:
        pass


def _can_model(robot: RobotConfig, camera: CameraConfig, n_cans: int) -> mujoco.MjModel:
    """A model with ``n_cans`` cans parked out of sight, moved per sample by place_obstacles."""
    return build_model(np.tile([[100.0, 0.0, 0.2, 0.5]], (n_cans, 1)), robot, camera)


Placer = Callable[[mujoco.MjModel, np.ndarray], None]
"""Moves a scene's obstacles into a model: place_obstacles (cans) or place_solids (mixed)."""


def _scene_model(robot: RobotConfig, camera: CameraConfig, n_cans: int, model: mujoco.MjModel | None,
                 mixed_objects: int | None) -> tuple[mujoco.MjModel, Placer]:
    """A renderer's model and the function that places a scene's obstacles in it: the given model
    or a new one (mixed slots for ``mixed_objects`` objects, else ``n_cans`` cans)."""
    place = place_solids if mixed_objects is not None else place_obstacles
    if model is not None:
        return model, place
    if mixed_objects is not None:
        return build_mixed_model(robot, camera, mixed_objects), place
    return _can_model(robot, camera, n_cans), place


def make_renderer(kind: str, robot: RobotConfig, camera: CameraConfig, n_cans: int,
                  mjcf: str | None = None, mixed_objects: int | None = None,
                  solids: np.ndarray | None = None) -> DepthRenderer:
    """The renderer called ``kind`` (one of RENDERERS): of a model with ``n_cans`` movable cans,
    of the mixed model with slots for ``mixed_objects`` objects (render takes (m, 8) solids), or
    of the world ``mjcf`` (from :func:`depthnav.scene.world_mjcf`) as it stands. The analytic
    renderer draws a world from its (n, 8) ``solids`` instead (gl and raycast ignore them)."""
    if kind == "analytic":
        assert mjcf is None or solids is not None, "the analytic renderer draws a world from solids="
        return AnalyticDepthRenderer(robot, camera, n_cans, solids, mixed_objects)
    model = mujoco.MjModel.from_xml_string(mjcf) if mjcf is not None else None
    if kind == "gl":
        return GLDepthRenderer(robot, camera, n_cans, model, mixed_objects)
    if kind == "raycast":
        return RaycastDepthRenderer(robot, camera, n_cans, model, mixed_objects)
    raise DepthnavError(f"unknown renderer {kind!r}; use one of {', '.join(RENDERERS)}")


def scene_renderer(kind: str, robot: RobotConfig, camera: CameraConfig, scene: SceneConfig) -> DepthRenderer:
    """The renderer ``kind`` of a generation config's scene family: ``scene.n_cans`` cans (render
    takes (n, 4) obstacles) or, for ``mixed``, slots for ``scene.max_objects`` objects (render
    takes (m, 8) solids); with a backdrop, :func:`backdrop_renderer`."""
    if scene.has_backdrop:
        return backdrop_renderer(kind, robot, camera, scene)
    if scene.family == "mixed":
        return make_renderer(kind, robot, camera, 0, mixed_objects=scene.max_objects)
    return make_renderer(kind, robot, camera, scene.n_cans)


def backdrop_renderer(kind: str, robot: RobotConfig, camera: CameraConfig, scene: SceneConfig) -> DepthRenderer:
    """The renderer ``kind`` of scenes with backdrop walls: render takes (m, 8) solids, the
    objects' (a cans scene's cans as cylinders) then the standing walls. gl and raycast move the
    slots of a model with the family's slots (``scene.n_cans`` cylinders, or a mixed model's)
    and one more box per wall of BACKDROP_WALLS."""
    mixed = scene.family == "mixed"
    cylinders = scene.max_objects if mixed else scene.n_cans
    boxes = (scene.solid_slots if mixed else 0) + len(BACKDROP_WALLS)
    if kind == "analytic":  # any mixed_objects: render takes solids, any number
        return AnalyticDepthRenderer(robot, camera, 0, mixed_objects=cylinders)
    if kind == "gl":
        return GLDepthRenderer(robot, camera, 0, build_slot_model(robot, camera, boxes, cylinders), cylinders)
    if kind == "raycast":
        return RaycastDepthRenderer(robot, camera, 0, build_slot_model(robot, camera, boxes, cylinders), cylinders)
    raise DepthnavError(f"unknown renderer {kind!r}; use one of {', '.join(RENDERERS)}")
