"""Depth frames recorded by a real robot: ROS 1 ``.bag`` files and ROS 2 bags (``.db3`` or
``.mcap``, or their directory) read with the pure-Python ``rosbags`` library, no ROS install.

Depth topics are sensor_msgs/Image topics of a depth encoding and sensor_msgs/CompressedImage
topics whose format says compressedDepth (:mod:`depthnav.deploy.compressed`); colour topics are
left out of the choice and named as such. Each message becomes one frame in the model's format:

- sensor_msgs/Image encodings ``16UC1`` (uint16 millimetres, 0 = no return) and ``32FC1``
  (float32 metres, NaN or 0 = no return), either byte order (``is_bigendian``), rows ``step``
  bytes apart;
- the recording's camera: ``--intrinsics fx,fy,cx,cy``, else the bag's sensor_msgs/CameraInfo
  beside the image topic (``/camera/depth/camera_info`` for ``/camera/depth/image_raw`` and for
  its transports ``.../image_raw/compressedDepth``), else the bag's only one: its K and, when D is
  non-zero, its lens distortion, undone while resampling; a rectified topic (``image_rect...``)
  is read with the projection matrix P and no distortion, as image_proc made it;
- resampled, padded and range cut by the one path of :mod:`depthnav.deploy.frames`.
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.config import CameraConfig
from depthnav.deploy.compressed import decode_compressed, depth_format
from depthnav.deploy.frames import FrameMap, Intrinsics, frame_map
from depthnav.errors import DepthnavError

ROS_EXTRA = "pip install 'depthnav[ros]'"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPE, COMPRESSED_TYPE = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ENCODINGS = ("16UC1", "32FC1")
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
            source, where = _intrinsics(reader, topic, intrinsics, spec)
            frames: list[Frame] = []
            mapping: FrameMap | None = None
            for conn, received, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, conn.msgtype)
                depth = decode_message(msg, conn.msgtype, spec)
                mapping = mapping or _mapping(source, depth.shape, camera, spec)
                frames.append(Frame(_stamp(msg, received), mapping.apply(depth, spec)))
    except DepthnavError:
        raise
    except Exception as exc:  # rosbags' own errors, and struct, OS and decoding errors of a damaged file
        why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise DepthnavError(f"{spec} is not a readable ROS bag ({why}); check the file, or record it again") from None
    if not frames or mapping is None:
        raise DepthnavError(f"{spec} holds no messages on {topic}")
    return Recording(frames, topic, where, mapping)


def _first(reader: Any, connections: list[Any]) -> Any:
    for conn, _, raw in reader.messages(connections=connections):
        return reader.deserialize(raw, conn.msgtype)
    return None


def _is_depth(msg: Any, msgtype: str) -> bool:
    if msg is None:
        return False
    if msgtype == IMAGE_TYPE:
        return msg.encoding in ENCODINGS
    return depth_format(msg.format) is not None


def _choose_topic(reader: Any, topic: str | None, spec: str) -> str:
    """``topic``, or the bag's only depth topic; its first message tells a depth topic from a colour one."""
    kinds = {c.topic: c.msgtype for c in reader.connections if c.msgtype in (IMAGE_TYPE, COMPRESSED_TYPE)}
    depth, other = [], []
    for name in sorted(kinds):
        msg = _first(reader, [c for c in reader.connections if c.topic == name])
        (depth if _is_depth(msg, kinds[name]) else other).append(name)
    left_out = f" (left out, not depth: {', '.join(other)})" if other else ""
    if topic is None:
        if not depth:
            raise DepthnavError(f"{spec} holds no depth image topic (Image {' or '.join(ENCODINGS)}, or "
                                f"compressedDepth){left_out}; record the camera's depth topic")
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


def _intrinsics(reader: Any, topic: str, given: Intrinsics | None, spec: str) -> tuple[Intrinsics, str]:
    """The recording's camera and where it came from: ``given``, else the CameraInfo beside
    ``topic``, else the bag's only one."""
    if given is not None:
        return given, "--intrinsics"
    infos = sorted({c.topic for c in reader.connections if c.msgtype == INFO_TYPE})
    beside = info_beside(topic)
    chosen = beside if beside in infos else infos[0] if len(infos) == 1 else None
    if chosen is None:
        found = f"it has {', '.join(infos)}" if infos else "it has none"
        raise DepthnavError(f"{spec} has no camera_info for {topic} ({found}); give the recording's intrinsics "
                            "with --intrinsics fx,fy,cx,cy")
    rectified = "rect" in posixpath.basename(image_topic(topic))
    for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == chosen]):
        camera = camera_from_info(reader.deserialize(raw, conn.msgtype), rectified)
        if camera is not None:
            return camera, chosen + (" (its P: a rectified topic)" if rectified else "")
    raise DepthnavError(f"{spec}: {chosen} holds no usable camera matrix K; give --intrinsics fx,fy,cx,cy")


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field in ROS 2 (lower case) or ROS 1 (upper case) spelling."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper(), None)


def camera_from_info(info: Any, rectified: bool = False) -> Intrinsics | None:
    """The camera of a sensor_msgs/CameraInfo: K and D; for a rectified image P (else K) and no
    distortion, since rectification already undid it. None when the matrix is unusable."""
    size = (int(info.width), int(info.height))
    p = np.asarray(_field(info, "p"), dtype=np.float64).ravel()
    if rectified and p.size == 12 and p[0] > 0 and p[5] > 0:
        return Intrinsics(float(p[0]), float(p[5]), float(p[2]), float(p[6]), *size)
    k = np.asarray(_field(info, "k"), dtype=np.float64).ravel()
    if k.size != 9 or not (k[0] > 0 and k[4] > 0):
        return None
    d = _field(info, "d")
    coefficients = () if rectified or d is None else tuple(float(c) for c in np.asarray(d, dtype=np.float64).ravel())
    return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), *size, str(info.distortion_model or ""),
                      coefficients)


def _mapping(source: Intrinsics, shape: tuple[int, int], camera: CameraConfig, spec: str) -> FrameMap:
    h, w = shape
    if source.width and source.height and (source.width, source.height) != (w, h):
        raise DepthnavError(f"{spec}: the images are {w}x{h} but the camera_info says "
                            f"{source.width}x{source.height}; give --intrinsics for the images")
    if not (source.width and source.height):
        source = Intrinsics(source.fx, source.fy, source.cx, source.cy, w, h, source.distortion_model,
                            source.distortion)
    return frame_map(source, camera, spec)


def _stamp(msg: Any, received: int) -> int:
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp or int(received)


def decode_message(msg: Any, msgtype: str, spec: str) -> np.ndarray:
    """(height, width) float32 metres of a depth message (Image or compressedDepth), NaN = no return."""
    return decode_compressed(msg, spec) if msgtype == COMPRESSED_TYPE else decode(msg, spec)


def decode(msg: Any, spec: str) -> np.ndarray:
    """(height, width) float32 metres of a sensor_msgs/Image, NaN = no return."""
    if msg.encoding not in ENCODINGS:
        raise DepthnavError(f"{spec}: image encoding {msg.encoding!r} is not a depth encoding depthnav reads "
                            f"({' or '.join(ENCODINGS)})")
    size = 2 if msg.encoding == "16UC1" else 4
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if step < w * size or data.size < h * step:
        raise DepthnavError(f"{spec}: an image's data ({data.size} bytes) does not hold {h} rows of {w} "
                            f"{msg.encoding} pixels ({step} bytes apart)")
    rows = data[: h * step].reshape(h, step)[:, : w * size]
    order = ">" if msg.is_bigendian else "<"
    if msg.encoding == "16UC1":
        mm = rows.copy().view(f"{order}u2")
        depth = mm.astype(np.float32) / 1000.0
        depth[mm == 0] = np.nan
    else:
        depth = rows.copy().view(f"{order}f4").astype(np.float32)
        with np.errstate(invalid="ignore"):
            depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth
