"""Episodes recorded as ROS 2 bags (`depthnav navigate --record DIR`): what a robot running the
episode would publish, stamped in simulated time (the episode's t), one MCAP bag per episode.

Layout: ``DIR/episode_<N>/`` is a rosbag2 bag directory (``metadata.yaml`` and
``episode_<N>.mcap``): ``ros2 bag play DIR/episode_<N>`` replays it, Foxglove and the ``mcap``
reader open the ``.mcap`` file, rosbags' AnyReader and ``depthnav predict`` either.

Topics (frames: ``map`` -> ``base_link`` -> ``camera_link`` -> ``camera_depth_optical_frame``):

- ``/camera/depth/image_raw`` sensor_msgs/Image 32FC1 metres (NaN = no return), every image the
  episode takes, with ``/camera/depth/camera_info`` (the model's K, D zeros) at the same stamp;
- ``/odom`` nav_msgs/Odometry and ``/tf`` (the whole chain) at every pose step, every step of a
  turn in place and every image;
- ``/global_path`` nav_msgs/Path when the global path changes, ``/plan`` nav_msgs/Path (the
  executed plan; empty when none was found) at every replanning;
- ``/candidates`` visualization_msgs/MarkerArray at every replanning: DELETEALL, then one
  LINE_STRIP per candidate (at most :data:`MAX_CANDIDATES`, evenly chosen, the chosen one always),
  up to its first colliding pose: blue free, red blocked (collides), green the chosen one;
- ``/costmap`` nav_msgs/OccupancyGrid of the cost map (or the seen global map), 100 occupied, 99
  inflated, 0 else, at replannings at most every :data:`COSTMAP_PERIOD` simulated seconds;
- ``/world`` visualization_msgs/MarkerArray of every solid (cylinders and boxes, walls included)
  and the goal, once at t = 0, offered transient local (latched);
- ``/learned/confidence`` std_msgs/Float32MultiArray: the learned planner's per-angle model
  output on each image it planned on, logged at that image's stamp (the angles are the model's,
  also in the bag's ``custom_data``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
import yaml

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.errors import DepthnavError
from depthnav.navigate import record_cdr as cdr
from depthnav.navigate.geometry import World
from depthnav.navigate.record_types import DEFINITIONS
from depthnav.navigate.results import world_label

MAP, BASE, CAMERA, OPTICAL = "map", "base_link", "camera_link", "camera_depth_optical_frame"
IMAGE, INFO, CONFIDENCE = "/camera/depth/image_raw", "/camera/depth/camera_info", "/learned/confidence"
TOPICS = {IMAGE: "sensor_msgs/msg/Image", INFO: "sensor_msgs/msg/CameraInfo", "/odom": "nav_msgs/msg/Odometry",
          "/tf": "tf2_msgs/msg/TFMessage", "/global_path": "nav_msgs/msg/Path", "/plan": "nav_msgs/msg/Path",
          "/candidates": "visualization_msgs/msg/MarkerArray", "/costmap": "nav_msgs/msg/OccupancyGrid",
          "/world": "visualization_msgs/msg/MarkerArray", CONFIDENCE: "std_msgs/msg/Float32MultiArray"}
"""Every topic a recording may hold and its type (a topic with no message is left out)."""
LATCHED = ("/world",)
OPTICAL_ROTATION = (-0.5, 0.5, -0.5, 0.5)
"""(x, y, z, w) from camera_link (x ahead, z up) to the optical frame (z ahead, x right, y down)."""
FREE, BLOCKED, CHOSEN = (0.12, 0.47, 0.71, 0.6), (0.84, 0.15, 0.16, 0.6), (0.17, 0.63, 0.17, 1.0)
"""RGBA of the candidates: free over their whole length, blocked (they collide), chosen."""
WALL, OBJECT, OVERHEAD, GOAL = (0.25, 0.25, 0.25, 1.0), (0.55, 0.34, 0.29, 1.0), (0.82, 0.71, 0.55, 0.6), \
    (0.17, 0.63, 0.17, 0.5)
"""RGBA of the world's markers: walls, objects, parts starting above 0.2 m (table tops), the goal."""
MAX_CANDIDATES = 200
"""Candidates drawn per replanning (MPPI samples 1000)."""
POSE_STRIDE = 5
"""Every this many poses of a candidate go into its line strip (and its last)."""
COSTMAP_PERIOD = 1.0
"""Simulated seconds between /costmap messages at least."""
LINE_WIDTH, CHOSEN_WIDTH, LINE_Z = 0.01, 0.03, 0.02
"""Line strips' widths and height above the floor, metres."""
STYLES = (("chosen", CHOSEN, CHOSEN_WIDTH), ("free", FREE, LINE_WIDTH), ("blocked", BLOCKED, LINE_WIDTH))
"""(namespace, colour, width) of the chosen, free and blocked candidates."""
_STRIPS = cdr.LineStrips(MAP, STYLES)


@dataclass(frozen=True)
class RecordTarget:
    """Which episodes a run records and the directory their bags go to (``--record DIR``, or
    ``DIR.new`` while an overwrite is built)."""

    directory: Path
    episode: int | None = None
    """Only this episode (``--episode N``); None: every one."""

    def wants(self, episode: int) -> bool:
        return self.episode is None or episode == self.episode

    def bag(self, episode: int) -> Path:
        """The bag directory of ``episode``."""
        return self.directory / f"episode_{episode}"

    def require_bags(self, finished: Iterable[int]) -> None:
        """Refuse to resume when a finished episode this run records has no bag here."""
        missing = [e for e in finished if self.wants(e) and not (self.bag(e) / "metadata.yaml").is_file()]
        if missing:
            raise DepthnavError(f"--record {self.directory} lacks the bag of finished episode {missing[0]} "
                                f"({len(missing)} missing); resume with the interrupted run's --record, or pass "
                                "--overwrite to run again")


def bag_metadata(cfg: NavigateConfig, spec: Any, result: Any, model: Any) -> dict[str, Any]:
    """What a bag's ``custom_data`` says of its episode (spec, outcome, the model's angles)."""
    angles = [] if model is None else [round(float(a), 6) for a in model.angles]
    return {"episode": spec.episode, "planner": spec.planner, "knowledge": spec.knowledge,
            "world": world_label(cfg), "density": spec.density, "barrels": spec.barrels, "scene": spec.scene,
            "seed": cfg.seed, "k": spec.k, "outcome": result.outcome, "time_s": round(result.time, 2),
            "confidence_angles": angles}


def nanoseconds(t: float) -> int:
    """A simulated time ``t`` seconds as a ROS stamp, nanoseconds."""
    return int(round(t * 1e9))


BAG_VERSION = 8
"""rosbag2 metadata version: 8 keeps each topic's QoS as a YAML string, as Humble's rosbag2 reads it."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


@lru_cache(maxsize=None)
def definition(msgtype: str) -> tuple[str, str]:
    """(message definition text, RIHS01 hash) of ``msgtype`` in ROS 2 Humble: the kept copy
    (:mod:`depthnav.navigate.record_types`), else rosbags' store's, once per process."""
    if msgtype in DEFINITIONS:
        return DEFINITIONS[msgtype]
    store = typestore()
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


def _latched_qos() -> list[Any]:
    """The transient-local QoS of a latched topic (none with an older rosbags)."""
    try:
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    except ImportError:
        return []
    never = QosTime(0, 0)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, never, never,
                QosLiveliness.AUTOMATIC, never, False)]


class _FastYaml:
    """Stands in for ruamel's ``YAML(typ="safe")`` while rosbags' Writer dumps a bag's metadata:
    the same data through PyYAML's safe dumper (libyaml's when present), about 10x faster; the
    dumps took most of a bag's writing time (two of about 8 ms each, against a few ms for the rest)."""

    def __init__(self, typ: str = "safe", **_: Any) -> None:
        self.default_flow_style = False

    def dump(self, data: Any, stream: Any) -> None:
        dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
        yaml.dump(data, stream, Dumper=dumper, default_flow_style=self.default_flow_style)


@contextmanager
def _fast_metadata() -> Iterator[None]:
    """rosbags' Writer dumping its metadata (and a topic's QoS) with :class:`_FastYaml` for the
    block; unchanged where this rosbags names its YAML otherwise. (Reading is not affected: the
    block only writes.)"""
    from rosbags.rosbag2 import metadata, writer

    modules = [m for m in (writer, metadata) if hasattr(m, "YAML")]  # metadata's dumps the latched QoS
    originals = [m.YAML for m in modules]
    for module in modules:
        module.YAML = _FastYaml
    try:
        yield
    finally:
        for module, original in zip(modules, originals):
            module.YAML = original


class EpisodeRecorder:
    """One episode's messages, encoded as the episode makes them and written as a bag at the
    end (:meth:`write`). It only reads what the episode hands it, so the episode is unchanged."""

    def __init__(self, embodiment: GenerateConfig, scene: World, goal_tolerance: float) -> None:
        self.camera = embodiment.camera
        self.messages: list[tuple[str, int, bytes]] = []
        self.seconds = 0.0
        """Wall seconds spent encoding the messages as the episode ran."""
        self.write_seconds = 0.0
        """Wall seconds spent writing the bag."""
        self._pose_ns = -1
        self._costmap_t = -math.inf
        self._route: Any = None
        t0 = time.perf_counter()
        cam = self.camera
        self._info = cdr.camera_info(OPTICAL, cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
        self._odom = cdr.odometry(MAP, BASE)
        self._tf = cdr.tf_message([(MAP, BASE, None), (BASE, CAMERA, (cam.mount_x, 0.0, cam.mount_z, *cdr.IDENTITY)),
                                   (CAMERA, OPTICAL, (0.0, 0.0, 0.0, *OPTICAL_ROTATION))])
        self.messages.append(("/world", 0, world_markers(scene, goal_tolerance)))
        self.seconds += time.perf_counter() - t0

    def moved(self, t: float, pose: np.ndarray, v: float, w: float) -> None:
        """The robot is at ``pose`` (x, y, heading) at ``t`` s, moving at ``v`` m/s and ``w`` rad/s."""
        t0 = time.perf_counter()
        ns = nanoseconds(t)
        if ns != self._pose_ns:  # one pose per stamp (tf refuses repeated stamps)
            self._pose_ns = ns
            stamp, where = cdr.stamp_bytes(ns), cdr.pose_bytes(pose)
            self.messages.append(("/odom", ns, self._odom.fill(stamp, where, cdr.twist_bytes(v, w))))
            self.messages.append(("/tf", ns, self._tf.fill(stamp, where, stamp, stamp)))
        self.seconds += time.perf_counter() - t0

    def looked(self, t: float, pose: np.ndarray, v: float, w: float, depth: np.ndarray) -> None:
        """The episode took ``depth`` (H, W) metres at ``pose`` at ``t`` s."""
        self.moved(t, pose, v, w)
        t0 = time.perf_counter()
        ns = nanoseconds(t)
        self.messages.append((IMAGE, ns, cdr.image_32fc1(ns, OPTICAL, depth)))
        self.messages.append((INFO, ns, self._info.fill(cdr.stamp_bytes(ns))))
        self.seconds += time.perf_counter() - t0

    def replanned(self, drive: Any) -> None:
        """A replanning of the episode ``drive`` (:class:`depthnav.navigate.episode._Drive`) just
        ran: its global path when new, its plan, its candidates, the cost map, the confidences."""
        t0 = time.perf_counter()
        ns, planner, route = nanoseconds(drive.t), drive.planner, drive.route
        if route.path is not self._route:
            self._route = route.path
            self.messages.append(("/global_path", ns, cdr.path(ns, MAP, _headed(route.path))))
        plan = np.zeros((0, 3)) if drive.plan is None else drive.plan.poses
        self.messages.append(("/plan", ns, cdr.path(ns, MAP, plan)))
        self.messages.append(("/candidates", ns, candidate_markers(ns, planner.last_checks)))
        if planner.last_confidence is not None:
            self.messages.append((CONFIDENCE, ns, cdr.float32_array("angle", planner.last_confidence)))
        grid = planner.knowledge if planner.knowledge.kind == "costmap" else \
            route.seen.marks if route.seen is not None else None
        if grid is not None and drive.t - self._costmap_t >= COSTMAP_PERIOD - 1e-9:
            self._costmap_t = drive.t
            cells = np.where(grid.occupied, 100, np.where(grid.inflated, 99, 0)).astype(np.int8)
            self.messages.append(("/costmap", ns, cdr.occupancy_grid(ns, MAP, cells, (grid.x0, grid.y0), grid.res)))
        self.seconds += time.perf_counter() - t0

    def write(self, bag: Path, custom: dict[str, Any]) -> None:
        """The bag directory ``bag`` (``bag/metadata.yaml``, ``bag/<name>.mcap``), built in
        ``<bag>.partial/`` and renamed into place when complete (replacing an older one);
        ``custom`` goes to its metadata's ``custom_data`` as JSON under ``depthnav``."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        t0 = time.perf_counter()
        staging = bag.with_name(bag.name + ".partial")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        inside = staging / bag.name
        with _fast_metadata(), Writer(inside, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
            writer.set_custom_data("depthnav", json.dumps(custom, sort_keys=True))
            used = dict.fromkeys(topic for topic, _, _ in self.messages)
            connections = {}
            for topic in (t for t in TOPICS if t in used):
                msgdef, digest = definition(TOPICS[topic])
                connections[topic] = writer.add_connection(
                    topic, TOPICS[topic], msgdef=msgdef, rihs01=digest,
                    offered_qos_profiles=_latched_qos() if topic in LATCHED else [])
            for topic, ns, data in sorted(self.messages, key=lambda m: m[1]):  # stable: stamps never go back
                writer.write(connections[topic], ns, data)
        if bag.exists():
            shutil.rmtree(bag)  # an interrupted run's bag of this episode
        os.replace(inside, bag)
        staging.rmdir()
        self.write_seconds += time.perf_counter() - t0


def _headed(points: np.ndarray) -> np.ndarray:
    """(K, 3) poses along the (K, 2) polyline ``points``, each heading along its segment."""
    points = np.asarray(points, dtype=float)
    step = np.diff(points, axis=0)
    heading = np.arctan2(step[:, 1], step[:, 0]) if len(step) else np.zeros(0)
    heading = np.concatenate([heading, heading[-1:] if len(heading) else [0.0]])
    return np.column_stack([points, heading])


def _strips(poses: np.ndarray, first: np.ndarray) -> np.ndarray:
    """(C, K, 3) points of line strips along candidates (C, P, 3) up to their first colliding
    pose ``first`` (C,) (at least 2 poses): every POSE_STRIDE-th pose and the last, a strip that
    ends early repeating its last point (drawn the same)."""
    steps = poses.shape[1]
    ends = np.clip(first, 2, steps) - 1
    grid = np.unique(np.r_[np.arange(0, steps, POSE_STRIDE), steps - 1])
    index = np.minimum(grid[None, :], ends[:, None])
    points = np.empty((*index.shape, 3))
    points[..., :2] = np.take_along_axis(poses[..., :2], index[..., None], axis=1)
    points[..., 2] = LINE_Z
    return points


def candidate_markers(ns: int, checks: list[Any]) -> bytes:
    """The MarkerArray of one replanning's checked candidates (``Planner.last_checks``): a
    DELETEALL, then each drawn candidate up to its first colliding pose (or the goal), in
    :data:`STYLES` order (chosen, free, blocked) within each stage."""
    total = sum(len(c.poses) for c in checks)
    drawn = []
    for c in checks:
        count = len(c.poses)
        picks = np.arange(count) if total <= MAX_CANDIDATES else \
            np.unique(np.linspace(0, count - 1, max(1, MAX_CANDIDATES * count // total)).astype(int))
        if c.chosen >= 0:
            picks = np.union1d(picks, [c.chosen])
        status = np.where(c.reached[picks] | (c.first[picks] >= c.poses.shape[1]), 1, 2)
        status[picks == c.chosen] = 0
        order = np.argsort(status, kind="stable")
        drawn.append((status[order], _strips(c.poses[picks[order]], c.first[picks[order]])))
    m = cdr.Cdr()
    m.u32(sum(len(d[0]) for d in drawn) + 1)
    cdr.marker(m, ns, MAP, "", 0, cdr.CUBE, cdr.DELETEALL)
    ident = 1
    for status, points in drawn:
        _STRIPS.add(m, ns, ident, status, points)
        ident += len(status)
    return m.bytes()


def world_markers(scene: World, goal_tolerance: float) -> bytes:
    """The MarkerArray of the world: each solid (n, 8) (kind, x, y, z0, z1, a, b, yaw) as a
    CYLINDER (radius a) or CUBE (half sides a, b, turned by yaw), and the goal's tolerance disc."""
    solids = np.asarray(scene.solids, dtype=float)
    n_walls = len(scene.walls)
    m = cdr.Cdr()
    m.u32(len(solids) + 1)
    for i, (kind, x, y, z0, z1, a, b, yaw) in enumerate(solids.tolist()):
        wall = i >= len(solids) - n_walls
        colour = WALL if wall else OVERHEAD if z0 > 0.2 else OBJECT
        space = "walls" if wall else "objects"
        pose = (x, y, (z0 + z1) / 2.0, *cdr.yaw_quaternion(yaw))
        if int(kind) == 0:
            cdr.marker(m, 0, MAP, space, i, cdr.CYLINDER, pose=pose, scale=(2 * a, 2 * a, z1 - z0), colour=colour)
        else:
            cdr.marker(m, 0, MAP, space, i, cdr.CUBE, pose=pose, scale=(2 * a, 2 * b, z1 - z0), colour=colour)
    gx, gy = scene.goal
    cdr.marker(m, 0, MAP, "goal", len(solids), cdr.CYLINDER, pose=(gx, gy, 0.005, *cdr.IDENTITY),
               scale=(2 * goal_tolerance, 2 * goal_tolerance, 0.01), colour=GOAL)
    return m.bytes()
