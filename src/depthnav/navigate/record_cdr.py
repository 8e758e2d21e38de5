"""The ROS 2 messages of an episode recording, encoded as CDR (the ROS 2 wire format) straight from
numpy arrays.

CDR as rosbag2 stores it: a 4-byte encapsulation header (plain CDR, little endian), then the
fields in order, each primitive aligned to its own size counted from the end of that header;
strings are a uint32 length (with the NUL), the bytes and a NUL; sequences a uint32 count then the
elements. rosbags' generic serializer builds one Python object per point and takes about 100 ms
for one replanning's fan of 200 candidates; these encoders write whole arrays at once, byte for
byte what rosbags writes (``tests/navigate/test_record.py`` compares the two on every message
type). Message layouts are ROS 2 Humble's.

Poses are (x, y, heading) world poses, metres and radians; stamps are nanoseconds.
"""

from __future__ import annotations

import math
import struct
from typing import Callable

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"
"""Plain CDR, little endian."""
LINE_STRIP, CUBE, CYLINDER = 4, 1, 3
ADD, DELETEALL = 0, 3
"""visualization_msgs/Marker's types and actions used here."""
IDENTITY = (0.0, 0.0, 0.0, 1.0)
"""The quaternion (x, y, z, w) of no rotation."""

_TIME = struct.Struct("<iI")
_U32, _I32, _U8, _F32 = struct.Struct("<I"), struct.Struct("<i"), struct.Struct("<B"), struct.Struct("<f")
_POSE, _TWIST = struct.Struct("<7d"), struct.Struct("<6d")


class Cdr:
    """One message being encoded: parts appended in order, ``n`` bytes so far after the header."""

    __slots__ = ("parts", "n")

    def __init__(self) -> None:
        self.parts: list[bytes | None] = [ENCAPSULATION]
        self.n = 0

    def slot(self, size: int, align: int) -> None:
        """A field of ``size`` bytes aligned to ``align`` left open (see :class:`Layout`)."""
        self.align(align)
        self.parts.append(None)
        self.n += size

    def align(self, size: int) -> None:
        pad = -self.n % size
        if pad:
            self.parts.append(bytes(pad))
            self.n += pad

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.n += len(data)

    def pack(self, fmt: struct.Struct, size: int, *values: float) -> None:
        """``values`` packed by ``fmt``, aligned to ``size`` bytes (its widest field)."""
        self.align(size)
        self.raw(fmt.pack(*values))

    def u32(self, value: int) -> None:
        self.pack(_U32, 4, value)

    def i32(self, value: int) -> None:
        self.pack(_I32, 4, value)

    def u8(self, value: int) -> None:
        self.raw(_U8.pack(value))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.u32(len(data))
        self.raw(data)

    def stamp(self, ns: int) -> None:
        """builtin_interfaces/Time of ``ns`` nanoseconds."""
        self.align(4)
        self.raw(stamp_bytes(ns))

    def header(self, ns: int, frame: str) -> None:
        """std_msgs/Header."""
        self.stamp(ns)
        self.string(frame)

    def f64(self, values: np.ndarray | tuple[float, ...]) -> None:
        """A fixed run of float64 (fixed arrays and nested structs of float64 alike)."""
        self.align(8)
        self.raw(np.asarray(values, dtype="<f8").tobytes())

    def sequence(self, values: np.ndarray, dtype: str) -> None:
        """A sequence of one primitive type (``dtype`` a little-endian numpy type, e.g. ``<f4``)."""
        data = np.ascontiguousarray(values, dtype=dtype)
        self.u32(data.size)
        if data.size:
            self.align(data.itemsize)
            self.raw(data.tobytes())

    def bytes(self) -> bytes:
        return b"".join(self.parts)  # type: ignore[arg-type]


class Layout:
    """A message whose only varying fields are fixed-size slots (:meth:`Cdr.slot`): its other
    bytes are encoded once, by ``build``, and each message joins them with the slots' values."""

    def __init__(self, build: Callable[[Cdr], None]) -> None:
        m = Cdr()
        build(m)
        self.pieces: list[bytes] = [b""]
        for part in m.parts:
            if part is None:
                self.pieces.append(b"")
            else:
                self.pieces[-1] += part
        self.slots = len(self.pieces) - 1

    def fill(self, *values: bytes) -> bytes:
        """The message with ``values`` in its slots, in order."""
        assert len(values) == self.slots
        out = [self.pieces[0]]
        for value, piece in zip(values, self.pieces[1:]):
            out += (value, piece)
        return b"".join(out)


def stamp_bytes(ns: int) -> bytes:
    """builtin_interfaces/Time of ``ns`` nanoseconds, for a stamp slot."""
    return _TIME.pack(ns // 1_000_000_000, ns % 1_000_000_000)


def yaw_quaternion(heading: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a turn by ``heading`` radians about z."""
    return (0.0, 0.0, math.sin(heading / 2.0), math.cos(heading / 2.0))


def image_32fc1(ns: int, frame: str, depth: np.ndarray) -> bytes:
    """sensor_msgs/Image: ``depth`` (H, W) metres as 32FC1, NaN = no return."""
    h, w = depth.shape
    m = Cdr()
    m.header(ns, frame)
    m.u32(h)
    m.u32(w)
    m.string("32FC1")
    m.u8(0)  # is_bigendian
    m.u32(4 * w)
    m.sequence(np.asarray(depth, dtype="<f4").reshape(-1).view(np.uint8), "u1")
    return m.bytes()


def camera_info(frame: str, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> Layout:
    """sensor_msgs/CameraInfo of a pinhole camera: K, R = I, P = [K | 0], D five zeros
    (plumb_bob); one slot, the stamp."""
    return Layout(lambda m: _camera_info(m, frame, width, height, fx, fy, cx, cy))


def _camera_info(m: Cdr, frame: str, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> None:
    m.slot(8, 4)
    m.string(frame)
    m.u32(height)
    m.u32(width)
    m.string("plumb_bob")
    m.sequence(np.zeros(5), "<f8")
    m.f64((fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0))
    m.f64(np.eye(3).ravel())
    m.f64((fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0))
    for _ in range(6):  # binning_x, binning_y, roi's x_offset, y_offset, height, width
        m.u32(0)
    m.u8(0)  # roi.do_rectify


def odometry(frame: str, child: str) -> Layout:
    """nav_msgs/Odometry with zero covariances; slots: the stamp, the pose (:func:`pose_bytes`)
    and the twist in the robot's frame (:func:`twist_bytes`)."""
    def build(m: Cdr) -> None:
        m.slot(8, 4)
        m.string(frame)
        m.string(child)
        m.slot(56, 8)
        m.f64(np.zeros(36))
        m.slot(48, 8)
        m.f64(np.zeros(36))
    return Layout(build)


def pose_bytes(pose: np.ndarray) -> bytes:
    """geometry_msgs/Pose of the world pose ``pose`` (x, y, heading) on the floor."""
    h = float(pose[2])
    return _POSE.pack(float(pose[0]), float(pose[1]), 0.0, 0.0, 0.0, math.sin(h / 2.0), math.cos(h / 2.0))


def twist_bytes(v: float, w: float) -> bytes:
    """geometry_msgs/Twist of ``v`` m/s ahead and ``w`` rad/s about z."""
    return _TWIST.pack(v, 0.0, 0.0, 0.0, 0.0, w)


def tf_message(transforms: list[tuple[str, str, tuple[float, ...] | None]]) -> Layout:
    """tf2_msgs/TFMessage of (parent, child, (tx, ty, tz, qx, qy, qz, qw)) transforms; slots: each
    one's stamp and, where the values are None, its transform (:func:`pose_bytes` of a pose)."""
    def build(m: Cdr) -> None:
        m.u32(len(transforms))
        for parent, child, values in transforms:
            m.slot(8, 4)
            m.string(parent)
            m.string(child)
            if values is None:
                m.slot(56, 8)
            else:
                m.f64(values)
    return Layout(build)


def path(ns: int, frame: str, poses: np.ndarray) -> bytes:
    """nav_msgs/Path through ``poses`` (K, 3), each stamped ``ns``: the first pose by the rules,
    the others (which start 8-byte aligned, so all alike) as one array."""
    poses = np.asarray(poses, dtype=float)
    m = Cdr()
    m.header(ns, frame)
    m.u32(len(poses))
    if not len(poses):
        return m.bytes()
    rows = np.zeros((len(poses), 7))
    rows[:, :2] = poses[:, :2]
    rows[:, 5], rows[:, 6] = np.sin(poses[:, 2] / 2.0), np.cos(poses[:, 2] / 2.0)
    m.header(ns, frame)
    m.f64(rows[0])
    rest = Cdr()
    rest.parts, rest.n = [], 0
    rest.header(ns, frame)
    rest.align(8)
    head = np.frombuffer(b"".join(rest.parts), np.uint8)  # type: ignore[arg-type]
    block = np.empty((len(poses) - 1, len(head) + 56), np.uint8)
    block[:, :len(head)] = head
    block[:, len(head):] = np.ascontiguousarray(rows[1:], dtype="<f8").view(np.uint8)
    m.raw(block.tobytes())
    return m.bytes()


def occupancy_grid(ns: int, frame: str, cells: np.ndarray, origin: tuple[float, float], resolution: float) -> bytes:
    """nav_msgs/OccupancyGrid of ``cells`` (nx, ny) int8 (0-100, -1 unknown), cell [i, j] at
    origin + (i, j) x resolution, metres."""
    nx, ny = cells.shape
    m = Cdr()
    m.header(ns, frame)
    m.stamp(ns)  # map_load_time
    m.pack(_F32, 4, resolution)
    m.u32(nx)
    m.u32(ny)
    m.f64((origin[0], origin[1], 0.0, *IDENTITY))
    m.sequence(np.ascontiguousarray(cells.T).reshape(-1), "i1")  # row-major: x fastest
    return m.bytes()


def float32_array(label: str, values: np.ndarray) -> bytes:
    """std_msgs/Float32MultiArray of one dimension named ``label``."""
    m = Cdr()
    m.u32(1)
    m.string(label)
    m.u32(len(values))
    m.u32(len(values))  # stride
    m.u32(0)  # data_offset
    m.sequence(values, "<f4")
    return m.bytes()


def marker(m: Cdr, ns: int, frame: str, space: str, ident: int, kind: int, action: int = ADD,
           pose: tuple[float, ...] = (0.0, 0.0, 0.0, *IDENTITY), scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
           colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
           points: np.ndarray | None = None) -> None:
    """One visualization_msgs/Marker appended to ``m`` (``space`` is its namespace), forever
    (lifetime 0); ``points`` (K, 3) metres for line strips."""
    m.header(ns, frame)
    m.string(space)
    m.i32(ident)
    m.i32(kind)
    m.i32(action)
    m.f64((*pose, *scale))
    m.align(4)
    m.raw(np.asarray(colour, dtype="<f4").tobytes())
    m.pack(_TIME, 4, 0, 0)  # lifetime
    m.u8(0)  # frame_locked
    if points is None or not len(points):
        m.u32(0)
    else:
        m.u32(len(points))
        m.f64(points)
    _marker_tail(m)


def _marker_tail(m: Cdr) -> None:
    """A marker's fields after its points, all empty."""
    m.u32(0)  # colors
    m.string("")  # texture_resource
    m.header(0, "")  # texture: an empty CompressedImage
    m.string("")
    m.u32(0)
    m.u32(0)  # uv_coordinates
    m.string("")  # text
    m.string("")  # mesh_resource
    m.string("")  # mesh_file: filename, data
    m.u32(0)
    m.u8(0)  # mesh_use_embedded_materials


class LineStrips:
    """LINE_STRIP markers appended to a MarkerArray as whole arrays. Every strip of one style
    (namespace, RGBA, width) with the same number of points and the same start alignment has the
    same bytes but for its stamp, id and points; after the first strip every strip starts at the
    same alignment (its points end 8-byte aligned and what follows them is the same), so a run of
    strips is one (n, bytes) array whose constant columns are encoded once by :func:`marker`'s
    rules (the tests hold both to rosbags' bytes)."""

    def __init__(self, frame: str, styles: tuple[tuple[str, tuple[float, ...], float], ...]) -> None:
        self.frame, self.styles = frame, styles
        self._templates: dict[tuple[int, int], tuple[bytes, bytes, bytes, bytes, bytes]] = {}

    def _template(self, start: int, style: int) -> tuple[bytes, bytes, bytes, bytes, bytes]:
        """(bytes before the stamp, between it and the id, between the id and the point count,
        between the count and the points, after them) of a strip starting ``start`` bytes past
        an 8-byte boundary."""
        key = (start, style)
        if key not in self._templates:
            space, colour, width = self.styles[style]
            m = Cdr()
            m.parts, m.n = [], start
            m.align(4)
            before, m.parts, m.n = b"".join(m.parts), [], m.n + 8  # type: ignore[arg-type]
            m.string(self.frame)
            m.string(space)
            m.align(4)
            middle, m.parts, m.n = b"".join(m.parts), [], m.n + 4  # type: ignore[arg-type]
            m.i32(LINE_STRIP)
            m.i32(ADD)
            m.f64((0.0, 0.0, 0.0, *IDENTITY, width, 0.0, 0.0))
            m.align(4)
            m.raw(np.asarray(colour, dtype="<f4").tobytes())
            m.pack(_TIME, 4, 0, 0)  # lifetime
            m.u8(0)  # frame_locked
            m.align(4)
            pre_count, m.parts, m.n = b"".join(m.parts), [], m.n + 4  # type: ignore[arg-type]
            m.align(8)
            pad, m.parts = b"".join(m.parts), []  # type: ignore[arg-type]
            _marker_tail(m)
            self._templates[key] = (before, middle, pre_count, pad, b"".join(m.parts))  # type: ignore[arg-type]
        return self._templates[key]

    def add(self, m: Cdr, ns: int, first_id: int, styles: np.ndarray, points: np.ndarray) -> None:
        """Strips through ``points`` (C, K, 3) metres (K >= 1; a shorter strip repeats its last
        point), stamped ``ns``, ids from ``first_id`` on, strip i of style ``styles[i]``."""
        stamp, count = stamp_bytes(ns), _U32.pack(points.shape[1])
        rows = np.ascontiguousarray(points, dtype="<f8").reshape(len(points), -1).view(np.uint8)
        i = 0
        while i < len(points):
            start = m.n % 8
            before, middle, pre_count, pad, tail = self._template(start, int(styles[i]))
            j = i + 1
            if len(tail) % 8 == start:  # the next strips start here too: one array for the run
                while j < len(points) and styles[j] == styles[i]:
                    j += 1
            ids = np.arange(first_id + i, first_id + j, dtype="<i4").view(np.uint8).reshape(-1, 4)
            columns = [np.frombuffer(before + stamp + middle, np.uint8), ids,
                       np.frombuffer(pre_count + count + pad, np.uint8), rows[i:j], np.frombuffer(tail, np.uint8)]
            block = np.empty((j - i, sum(c.shape[-1] for c in columns)), np.uint8)
            at = 0
            for column in columns:
                block[:, at:at + column.shape[-1]] = column
                at += column.shape[-1]
            m.raw(block.tobytes())
            i = j
