"""Depth frames recorded by a real robot: ROS 1 ``.bag`` files and ROS 2 bags (``.db3`` or
``.mcap``, or their directory) read with the pure-Python ``rosbags`` library, no ROS install.

Depth topics are sensor_msgs/Image topics of a depth encoding and sensor_msgs/CompressedImage
topics whose format says compressedDepth (:mod:`depthnav.deploy.compressed`); colour topics are
left out of the choice and named as such. Each message becomes one frame in the model's format:

- sensor_msgs/Image encodings ``16UC1`` and ``mono16`` (uint16 millimetres, 0 = no return) and
  ``32FC1`` (float32 metres, NaN or 0 = no return), either byte order (``is_bigendian``), rows
  ``step`` bytes apart;
- the recording's camera: ``--intrinsics fx,fy,cx,cy``, else the bag's sensor_msgs/CameraInfo
  beside the image topic (``/camera/depth/camera_info`` for ``/camera/depth/image_raw`` and for
  its transports ``.../image_raw/compressedDepth``), else the bag's only one: its K and, when D is
  non-zero, its lens distortion, undone while resampling; a rectified topic (``image_rect...``)
  is read with the projection matrix P and no distortion, as image_proc made it;
- resampled, padded and range cut by the one path of :mod:`depthnav.deploy.frames`.

A message that is no depth frame (it does not deserialize, its layout or depths are corrupt,
:mod:`depthnav.deploy.depth_image`; its PNG does not decode; it is of another size than the
camera_info, the ``--intrinsics`` width and height, or else the first frame) is skipped with a
``warning:`` line naming the topic, the message's index and stamp and what is wrong (the first
:data:`MAX_SKIP_LINES`, then one line for the rest); when every message is skipped, the
recording is refused in one line.
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.camera_info import pinhole_problem
from depthnav.config import CameraConfig
from depthnav.deploy.compressed import decode_compressed, depth_format
from depthnav.deploy.depth_image import ENCODINGS, FrameError, decode_image
from depthnav.deploy.frames import FrameMap, Intrinsics, frame_map
from depthnav.errors import DepthnavError

ROS_EXTRA = "pip install 'depthnav[ros]'"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPE, COMPRESSED_TYPE = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
MAX_SKIP_LINES = 10
"""Skipped messages named one ``warning:`` line each; the rest share one line."""
SAMPLED = 3
NO_MATRIX = "no usable camera matrix K"
"""Messages of a topic looked at to tell a depth topic from a colour one (a corrupt first one is passed over)."""
TRANSPORTS = ("compressedDepth", "compressed")
"""image_transport topic suffixes: the camera_info sits beside the image topic they extend."""


@dataclass
class Frame:
    stamp_ns: int
    """The message's header stamp, nanoseconds (the bag's receive time when the stamp is 0)."""
    depth: np.ndarray
    """(H, W) float32 z-depth at the model's intrinsics, metres, NaN = no return."""


@dataclass
class Recording:
    """A bag's depth topic in the model's format."""

    frames: list[Frame]
    topic: str
    where: str
    """Where the intrinsics came from, for the report."""
    mapping: FrameMap
    """The resampling every frame went through (its warnings and notes)."""
    skipped: list[str] = field(default_factory=list)
    """``warning:`` lines (without the prefix) for the messages that were no depth frame."""
    messages: int = 0
    """Messages on the topic, skipped ones included."""


def is_recording(spec: str) -> bool:
    """Whether ``spec`` names a bag: a .bag/.db3/.mcap file or a ROS 2 bag directory."""
    path = Path(spec)
    return path.suffix in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def read_recording(spec: str, topic: str | None, camera: CameraConfig,
                   intrinsics: Intrinsics | None = None) -> Recording:
    """Every depth frame of ``topic`` (default: the bag's only depth topic) in the bag ``spec``,
    in the model format of ``camera``; one-line errors for everything that is not so."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DepthnavError(f"reading ROS bags needs the rosbags package: {ROS_EXTRA}") from None
    path = Path(spec)
    if not path.exists():
        raise DepthnavError(f"recording {path} does not exist; give a ROS 1 .bag, or a ROS 2 bag (.db3, .mcap or "
                            "its directory)")
    if path.is_file() and path.suffix != ".bag":
        path = path.parent  # a ROS 2 bag is read through its directory
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            topic = _choose_topic(reader, topic, spec)
            connections = [c for c in reader.connections if c.topic == topic]
            if sum(int(getattr(c, "msgcount", 1)) for c in connections) == 0:  # before its camera_info is sought
                raise DepthnavError(f"{spec} holds no messages on {topic} (the topic is declared but empty); "
                                    "record it again, or choose another --topic")
            source, where, notes = _intrinsics(reader, topic, intrinsics, spec)
            frames = _Frames(spec, topic, source, camera, where)
            for conn, received, raw in reader.messages(connections=connections):
                frames.add(reader, conn, int(received), raw)
    except DepthnavError:
        raise
    except Exception as exc:  # rosbags' own errors, and struct, OS and decoding errors of a damaged file
        why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise DepthnavError(f"{spec} is not a readable ROS bag ({why}); check the file, or record it again") from None
    recording = frames.recording()
    recording.skipped[:0] = notes
    return recording


class _Frames:
    """The frames of one topic as its messages are read: each deserialized, decoded, checked
    (its layout and depths, its size against the camera's) and resampled, or skipped."""

    def __init__(self, spec: str, topic: str, source: Intrinsics, camera: CameraConfig, where: str) -> None:
        self.spec, self.topic, self.source, self.camera, self.where = spec, topic, source, camera, where
        self.frames: list[Frame] = []
        self.skipped: list[tuple[str, str]] = []
        """(which message, what is wrong) of each skipped message."""
        self.mapping: FrameMap | None = None
        self.count = 0

    def add(self, reader: Any, conn: Any, received: int, raw: bytes) -> None:
        """The next message on the topic (received at ``received`` ns, bag time), as a frame or skipped."""
        index, self.count = self.count, self.count + 1
        try:
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = _stamp(msg, received)
        except Exception as exc:  # the deserializer's errors of corrupt bytes
            why = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
            self.skipped.append((f"message {index} (received at {received / 1e9:.3f} s)",
                                 f"it does not deserialize as {conn.msgtype} ({why}): its bytes are corrupt"))
            return
        try:
            depth = decode_message(msg, conn.msgtype, self.spec)
            self._check_size(depth.shape)
        except FrameError as exc:
            self.skipped.append((f"message {index} (stamp {stamp / 1e9:.3f} s)", exc.problem))
            return
        if self.mapping is None:
            h, w = depth.shape
            self.mapping = frame_map(replace(self.source, width=w, height=h), self.camera, self.spec)
        self.frames.append(Frame(stamp, self.mapping.apply(depth, self.spec)))

    def _check_size(self, shape: tuple[int, int]) -> None:
        """A :class:`FrameError` for a frame of another size than the camera's (the camera_info's,
        the --intrinsics width and height) or, when it gives none, the first frame's."""
        h, w = shape
        if self.source.width and self.source.height:
            size, said = (self.source.width, self.source.height), (
                "--intrinsics gives" if self.where == "--intrinsics" else f"the camera_info ({self.where}) says")
            remedy = "give the images' camera with --intrinsics fx,fy,cx,cy,width,height"
        elif self.mapping is not None:
            size, said = (self.mapping.source.width, self.mapping.source.height), "the first frame is"
            remedy = "a topic's frames share one size; give --intrinsics fx,fy,cx,cy,width,height for the size to read"
        else:
            return
        if (w, h) != size:
            raise FrameError(self.spec, f"the image is {w}x{h} but {said} {size[0]}x{size[1]}; {remedy}")

    def recording(self) -> Recording:
        """The frames read, with a warning line per skipped message; a one-line error when none is left."""
        if not self.frames or self.mapping is None:
            raise DepthnavError(self._nothing_left())
        lines = [f"{self.spec}: skipped {at} of {self.topic}: {problem}" for at, problem in
                 self.skipped[:MAX_SKIP_LINES]]
        if len(self.skipped) > MAX_SKIP_LINES:
            at, problem = self.skipped[-1]
            lines.append(f"{self.spec}: skipped {len(self.skipped) - MAX_SKIP_LINES} more messages of {self.topic} "
                         f"(the last: {at}: {problem})")
        return Recording(self.frames, self.topic, self.where, self.mapping, lines, self.count)

    def _nothing_left(self) -> str:
        """The one line for a topic none of whose messages is a frame."""
        if not self.skipped:
            return f"{self.spec} holds no messages on {self.topic}"
        problems = {problem for _, problem in self.skipped}
        at, first = self.skipped[0]
        if len(problems) == 1:
            which = (f"the one message on {self.topic} is" if self.count == 1 else
                     f"all {self.count} messages on {self.topic} are")
            return f"{self.spec}: {which} unusable: {first}"
        return (f"{self.spec}: none of the {self.count} messages on {self.topic} is a usable depth frame "
                f"({len(problems)} different problems); the first, {at}: {first}")


def _is_depth(reader: Any, connections: list[Any], msgtype: str) -> bool:
    """Whether one of the topic's first :data:`SAMPLED` messages is depth (an Image of a depth
    encoding, a compressedDepth CompressedImage); a message that does not deserialize is passed over."""
    for i, (conn, _, raw) in enumerate(reader.messages(connections=connections)):
        if i >= SAMPLED:
            break
        try:
            msg = reader.deserialize(raw, conn.msgtype)
            if (str(msg.encoding) in ENCODINGS) if msgtype == IMAGE_TYPE else depth_format(msg.format) is not None:
                return True
        except Exception:  # corrupt bytes: the message is named when the topic is read
            continue
    return False


def _choose_topic(reader: Any, topic: str | None, spec: str) -> str:
    """``topic``, or the bag's only depth topic; its first messages tell a depth topic from a colour one."""
    kinds = {c.topic: c.msgtype for c in reader.connections if c.msgtype in (IMAGE_TYPE, COMPRESSED_TYPE)}
    depth, other = [], []
    for name in sorted(kinds):
        depth_topic = _is_depth(reader, [c for c in reader.connections if c.topic == name], kinds[name])
        (depth if depth_topic else other).append(name)
    left_out = f" (left out, not depth: {', '.join(other)})" if other else ""
    if topic is None:
        if not depth:
            raise DepthnavError(f"{spec} holds no depth image topic (Image 16UC1 or 32FC1, or compressedDepth)"
                                f"{left_out}; record the camera's depth topic (mono16 is read too)")
        if len(depth) > 1:
            raise DepthnavError(f"{spec} holds {len(depth)} depth image topics ({', '.join(depth)}){left_out}; "
                                "choose one with --topic")
        return depth[0]
    if topic not in kinds:
        raise DepthnavError(f"{spec} has no image topic {topic}; its depth image topics: {', '.join(depth) or 'none'}"
                            f"{left_out}")
    return topic


def image_topic(topic: str) -> str:
    """The image topic a transport topic extends (``/camera/depth/image_raw`` for
    ``/camera/depth/image_raw/compressedDepth``); ``topic`` itself when it is one."""
    return posixpath.dirname(topic) if posixpath.basename(topic) in TRANSPORTS else topic


def info_beside(topic: str) -> str:
    """The camera_info topic beside an image topic or its transport."""
    return posixpath.join(posixpath.dirname(image_topic(topic)), "camera_info")


def _intrinsics(reader: Any, topic: str, given: Intrinsics | None, spec: str) -> tuple[Intrinsics, str, list[str]]:
    """The recording's camera, where it came from and ``warning:`` lines (without the prefix) for
    CameraInfo messages passed over: ``given``, else the first CameraInfo message beside ``topic``
    (else the bag's only CameraInfo topic) that deserializes into a pinhole camera's; a one-line
    error when none does."""
    if given is not None:
        return given, "--intrinsics", []
    infos = sorted({c.topic for c in reader.connections if c.msgtype == INFO_TYPE})
    beside = info_beside(topic)
    chosen = beside if beside in infos else infos[0] if len(infos) == 1 else None
    if chosen is None:
        found = f"it has {', '.join(infos)}" if infos else "it has none"
        raise DepthnavError(f"{spec} has no camera_info for {topic} ({found}); give the recording's intrinsics "
                            "with --intrinsics fx,fy,cx,cy")
    rectified = "rect" in posixpath.basename(image_topic(topic))
    passed: list[tuple[int, str]] = []
    """(index, what is wrong) of each CameraInfo message passed over."""
    for index, (conn, _, raw) in enumerate(reader.messages(connections=[c for c in reader.connections
                                                                         if c.topic == chosen])):
        try:
            camera = camera_from_info(reader.deserialize(raw, conn.msgtype), rectified)
        except Exception:  # corrupt bytes
            passed.append((index, "it does not deserialize"))
            continue
        if camera is None:
            passed.append((index, NO_MATRIX))
            continue
        problem = pinhole_problem(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy) \
            if camera.width and camera.height else None  # else checked at the frames' size
        if problem is None:
            notes = [f"{spec}: passed over {len(passed)} {chosen} message(s) (the first, message {passed[0][0]}: "
                     f"{passed[0][1]}); the camera is message {index}'s"] if passed else []
            return camera, chosen + (" (its P: a rectified topic)" if rectified else ""), notes
        passed.append((index, problem))
    calibrations = [(i, p) for i, p in passed if p not in ("it does not deserialize", NO_MATRIX)]
    if calibrations:
        raise DepthnavError(f"{spec}: {chosen} holds no pinhole camera's calibration (message {calibrations[0][0]}: "
                            f"{calibrations[0][1]}); check the camera_info, or give --intrinsics fx,fy,cx,cy")
    raise DepthnavError(f"{spec}: {chosen} holds no usable camera matrix K; give --intrinsics fx,fy,cx,cy")


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field in ROS 2 (lower case) or ROS 1 (upper case) spelling."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper(), None)


def camera_from_info(info: Any, rectified: bool = False) -> Intrinsics | None:
    """The camera of a sensor_msgs/CameraInfo: K and D; for a rectified image P (else K) and no
    distortion, since rectification already undid it. None when the matrix is unusable (fx, fy
    not positive, a value not finite)."""
    size = (int(info.width), int(info.height))
    p = np.asarray(_field(info, "p"), dtype=np.float64).ravel()
    if rectified and p.size == 12 and p[0] > 0 and p[5] > 0 and np.isfinite(p[[0, 2, 5, 6]]).all():
        return Intrinsics(float(p[0]), float(p[5]), float(p[2]), float(p[6]), *size)
    k = np.asarray(_field(info, "k"), dtype=np.float64).ravel()
    if k.size != 9 or not (k[0] > 0 and k[4] > 0 and np.isfinite(k[[0, 2, 4, 5]]).all()):
        return None
    d = _field(info, "d")
    coefficients = () if rectified or d is None else tuple(float(c) for c in np.asarray(d, dtype=np.float64).ravel())
    return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), *size, str(info.distortion_model or ""),
                      coefficients)


def _stamp(msg: Any, received: int) -> int:
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp or int(received)


def decode_message(msg: Any, msgtype: str, spec: str) -> np.ndarray:
    """(height, width) float32 metres of a depth message (Image or compressedDepth), NaN = no return."""
    return decode_compressed(msg, spec) if msgtype == COMPRESSED_TYPE else decode_image(msg, spec)


