"""A real camera's calibration as depthnav camera settings: `depthnav generate --camera-info`.

Reads a sensor_msgs/CameraInfo in any of the forms a robot's user has it:

- the YAML that ROS's ``camera_calibration`` writes (``image_width``, ``image_height``,
  ``camera_matrix: {data: [...]}``, ``distortion_model``, ``distortion_coefficients``);
- the YAML of one message (``ros2 topic echo --once .../camera_info``: ``width``, ``height``,
  ``k``, ``d``; ROS 1's ``K``, ``D`` too);
- ``BAG:TOPIC``, the first message on a CameraInfo topic of a ROS 1 or ROS 2 bag (needs
  ``rosbags``: ``pip install 'depthnav[ros]'``).

and scales it to the image size the model is trained at. Pixel centres are 0-indexed, so a
pixel's edges are at u +- 0.5 and scaling by s = W' / W maps u to (u + 0.5) s - 0.5: fx' = s fx,
cx' = (cx + 0.5) s - 0.5 (the same with the rows). The simulated camera is the ideal pinhole; a
recording's distortion is undone when `predict` resamples it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthnav.analytic_renderer import AnalyticDepthRenderer
from depthnav.config import CameraConfig, GenerateConfig, load_config
from depthnav.config.generate import MIN_IMAGE_SIDE
from depthnav.errors import DepthnavError

INFO_TYPE = "sensor_msgs/msg/CameraInfo"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
DEFAULT_WIDTH = 160
"""Without --image-size, the calibration is divided by the smallest whole factor that brings its
width to at most this many pixels (640x480 -> 160x120, a Kinect's 4x decimation)."""
MAX_FOV = CameraConfig.MAX_FOV
"""Widest field of view on either axis, degrees (170): nearer 180 a pinhole camera maps the whole
view into a few pixels about its principal point."""
MAX_EDGE_ANGLE = MAX_FOV / 2
"""Largest angle, degrees (85), from the optical axis to an edge of the image: a principal point
near one edge with a tiny focal length puts that side nearly 90 deg off axis however narrow the
other side is."""


def edge_angles(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> dict[str, float]:
    """Degrees from the optical axis to each outer pixel edge (left, right, top, bottom) of a
    ``width`` x ``height`` pixel image with focal lengths ``fx``, ``fy`` and principal point
    ``cx``, ``cy`` (pixels, 0-indexed pixel centres, so the edges are at -0.5 and width - 0.5);
    negative when the principal point lies beyond that edge."""
    return {"left": math.degrees(math.atan((cx + 0.5) / fx)),
            "right": math.degrees(math.atan((width - 0.5 - cx) / fx)),
            "top": math.degrees(math.atan((cy + 0.5) / fy)),
            "bottom": math.degrees(math.atan((height - 0.5 - cy) / fy))}


def pinhole_problem(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> str | None:
    """What makes these intrinsics (pixels) of a ``width`` x ``height`` image no pinhole camera's,
    as a phrase for a one-line error, or None: fx, fy not positive and finite, cx, cy not finite,
    the principal point outside the image (beyond its outer pixel edges), a field of view over
    :data:`MAX_FOV` on an axis, or an edge more than :data:`MAX_EDGE_ANGLE` off the optical axis."""
    if not (all(math.isfinite(v) for v in (fx, fy, cx, cy)) and fx > 0 and fy > 0):
        return f"fx, fy ({fx:g}, {fy:g}) must be positive finite pixels and cx, cy ({cx:g}, {cy:g}) finite"
    if not (-0.5 <= cx <= width - 0.5 and -0.5 <= cy <= height - 0.5):
        return f"the principal point ({cx:g}, {cy:g}) lies outside its {width}x{height} frames"
    e = edge_angles(width, height, fx, fy, cx, cy)
    fov = f"{e['left'] + e['right']:.1f} x {e['top'] + e['bottom']:.1f} deg"
    if max(e["left"] + e["right"], e["top"] + e["bottom"]) > MAX_FOV:
        return (f"fx {fx:g}, fy {fy:g} give its {width}x{height} frames a field of view of {fov}, wider than the "
                f"{MAX_FOV:g} deg depthnav takes for a pinhole camera")
    side = max(e, key=lambda k: e[k])
    if e[side] > MAX_EDGE_ANGLE:
        return (f"fx {fx:g}, fy {fy:g} with the principal point ({cx:g}, {cy:g}) put the {side} edge of its "
                f"{width}x{height} frames {e[side]:.1f} deg off the optical axis (a field of view of {fov}), beyond "
                f"the {MAX_EDGE_ANGLE:g} deg a pinhole camera sees to one side")
    return None


@dataclass
class CameraInfo:
    """A pinhole calibration: image size and intrinsics in pixels, and the lens distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = ""
    distortion: tuple[float, ...] = ()

    @property
    def distorted(self) -> bool:
        return any(abs(c) > 0 for c in self.distortion)


def read_camera_info(spec: str) -> CameraInfo:
    """The calibration named by ``spec``: a YAML file or ``BAG:TOPIC``; a one-line error otherwise."""
    path = Path(spec)
    if not path.is_file() and ":" in spec:
        bag, _, topic = spec.rpartition(":")
        if Path(bag).exists():
            return _from_bag(bag, topic)
    if (path.is_dir() and (path / "metadata.yaml").is_file()) or (path.is_file() and path.suffix in BAG_SUFFIXES):
        raise DepthnavError(f"--camera-info {spec} is a bag: name its CameraInfo topic after a colon, e.g. "
                            f"{spec}:/camera/depth/camera_info")
    if not path.is_file():
        raise DepthnavError(f"--camera-info {spec} is neither a file nor BAG:TOPIC of an existing bag; give the "
                            "YAML camera_calibration wrote (e.g. ~/.ros/camera_info/depth.yaml) or BAG:/camera/depth/camera_info")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError, OSError):
        raise DepthnavError(f"--camera-info {spec} is not readable YAML; give a CameraInfo YAML file") from None
    if not isinstance(data, dict):
        raise DepthnavError(f"--camera-info {spec} holds no CameraInfo mapping; give a CameraInfo YAML file")
    return _from_mapping(data, spec)


def _matrix(value: Any) -> list[float]:
    """The numbers of a matrix written as ``{rows, cols, data}`` or a plain list."""
    if isinstance(value, dict):
        value = value.get("data")
    return [float(v) for v in value] if isinstance(value, (list, tuple)) else []


def _pixels(value: Any) -> int:
    """A whole number of pixels (a ValueError for 640.5 or text, rather than cutting it down)."""
    if isinstance(value, bool) or float(value) != int(float(value)):
        raise ValueError(f"{value!r} is not a whole number of pixels")
    return int(float(value))


def _from_mapping(data: dict[str, Any], spec: str) -> CameraInfo:
    """A CameraInfo from the mapping of either YAML form."""
    try:
        width = _pixels(data.get("image_width", data.get("width", 0)))
        height = _pixels(data.get("image_height", data.get("height", 0)))
        k = _matrix(data.get("camera_matrix", data.get("k", data.get("K"))))
        d = _matrix(data.get("distortion_coefficients", data.get("d", data.get("D", []))))
    except (TypeError, ValueError):
        raise DepthnavError(f"--camera-info {spec}: its sizes are not whole numbers or its matrices not numbers; "
                            "give a CameraInfo YAML file as camera_calibration writes it") from None
    model = str(data.get("distortion_model", "") or "")
    return checked_info(CameraInfo(width, height, *(k[i] if len(k) == 9 else 0.0 for i in (0, 4, 2, 5)),
                                   model, tuple(d)), spec)


def checked_info(info: CameraInfo, spec: str) -> CameraInfo:
    """``info`` when it describes a usable pinhole camera; a one-line error naming what is wrong."""
    if info.width <= 0 or info.height <= 0:
        raise DepthnavError(f"--camera-info {spec} gives no image size (image_width/image_height or width/height)")
    values = (info.fx, info.fy, info.cx, info.cy)
    if not (all(math.isfinite(v) for v in values) and info.fx > 0 and info.fy > 0):
        raise DepthnavError(f"--camera-info {spec} has no usable camera matrix (K = [fx 0 cx; 0 fy cy; 0 0 1] "
                            "with fx, fy > 0); calibrate the camera or give another file")
    if not (0 <= info.cx <= info.width - 1 and 0 <= info.cy <= info.height - 1):
        raise DepthnavError(f"--camera-info {spec}: the principal point ({info.cx:g}, {info.cy:g}) lies outside "
                            f"its {info.width}x{info.height} image; check the file")
    if not all(math.isfinite(c) for c in info.distortion):
        raise DepthnavError(f"--camera-info {spec}: its distortion coefficients are not finite numbers")
    problem = pinhole_problem(info.width, info.height, info.fx, info.fy, info.cx, info.cy)
    if problem is not None:
        raise DepthnavError(f"--camera-info {spec}: {problem}; check the calibration (a fisheye lens is "
                            "calibrated as equidistant)")
    return info


def _from_bag(bag: str, topic: str) -> CameraInfo:
    """The first CameraInfo message on ``topic`` of the bag ``bag``."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DepthnavError("reading a camera_info from a bag needs rosbags: pip install 'depthnav[ros]'") from None
    path = Path(bag)
    path = path.parent if path.is_file() and path.suffix in (".db3", ".mcap") else path
    spec = f"{bag}:{topic}"
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            infos = sorted({c.topic for c in reader.connections if c.msgtype == INFO_TYPE})
            if topic not in infos:
                raise DepthnavError(f"--camera-info {spec}: the bag has no CameraInfo topic {topic}; its CameraInfo "
                                    f"topics: {', '.join(infos) or 'none'}")
            for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == topic]):
                msg = reader.deserialize(raw, conn.msgtype)
                k = np.asarray(getattr(msg, "k", getattr(msg, "K", [])), dtype=np.float64).ravel()
                d = tuple(float(v) for v in np.asarray(getattr(msg, "d", getattr(msg, "D", [])), np.float64).ravel())
                info = CameraInfo(int(msg.width), int(msg.height), *(float(k[i]) if k.size == 9 else 0.0
                                                                      for i in (0, 4, 2, 5)),
                                  str(msg.distortion_model), d)
                return checked_info(info, spec)
    except DepthnavError:
        raise
    except Exception as exc:  # rosbags' own errors and those of a damaged file
        why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise DepthnavError(f"--camera-info {spec}: {bag} is not a readable ROS bag ({why})") from None
    raise DepthnavError(f"--camera-info {spec}: the topic holds no messages")


def parse_size(text: str | None, info: CameraInfo) -> tuple[int, int]:
    """(width, height) of ``--image-size WxH``, or the default of :data:`DEFAULT_WIDTH`."""
    if text is None:
        factor = max(1, math.ceil(info.width / DEFAULT_WIDTH))
        size = round(info.width / factor), round(info.height / factor)
        if min(size) < MIN_IMAGE_SIDE:
            raise DepthnavError(f"--camera-info {info.width}x{info.height} divided down to at most {DEFAULT_WIDTH} wide "
                                f"is {size[0]}x{size[1]}, under {MIN_IMAGE_SIDE} px a side; give --image-size WxH")
        return size
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise DepthnavError(f"--image-size {text!r} must be WIDTHxHEIGHT in pixels, e.g. 160x120") from None
    if not (0 < width <= info.width and 0 < height <= info.height):
        raise DepthnavError(f"--image-size {text} must be positive and at most the calibration's "
                            f"{info.width}x{info.height} (depthnav downsamples a camera, never invents pixels)")
    if min(width, height) < MIN_IMAGE_SIDE:
        raise DepthnavError(f"--image-size {text} must be at least {MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}: smaller images hold "
                            "too little to learn from")
    return width, height


def camera_settings(info: CameraInfo, size: tuple[int, int]) -> dict[str, float | int]:
    """The ``camera.*`` values of ``info`` scaled to ``size`` (width, height)."""
    width, height = size
    sx, sy = width / info.width, height / info.height
    return {"width": width, "height": height, "fx": info.fx * sx, "fy": info.fy * sy,
            "cx": (info.cx + 0.5) * sx - 0.5, "cy": (info.cy + 0.5) * sy - 0.5}


def camera_overrides(spec: str, size_text: str | None) -> tuple[list[str], str]:
    """(``--set`` overrides of the camera section, a line saying what they came from) for
    `depthnav generate --camera-info SPEC [--image-size WxH]`."""
    info = read_camera_info(spec)
    settings = camera_settings(info, parse_size(size_text, info))
    overrides = [f"camera.{k}={v!r}" for k, v in settings.items()]
    line = (f"camera from {spec}: {info.width}x{info.height} fx {info.fx:g} fy {info.fy:g} cx {info.cx:g} "
            f"cy {info.cy:g} -> {settings['width']}x{settings['height']} fx {settings['fx']:.4f} fy "
            f"{settings['fy']:.4f} cx {settings['cx']:.4f} cy {settings['cy']:.4f}")
    if info.distorted:
        line += (f"; its {info.distortion_model or 'lens'} distortion is not simulated (the model's camera is the "
                 "ideal pinhole), `depthnav predict` undoes it on recordings")
    return overrides, line


def generate_overrides(spec: str | None, size_text: str | None, from_run: Path | None, config: Path | None = None,
                       overrides: list[str] | None = None) -> tuple[list[str], str]:
    """:func:`camera_overrides` for `depthnav generate`, after checking the options go together
    and that the config they make with ``config`` and the ``overrides`` (the other --set values,
    which win) is one the renderer takes: its error, not the camera line, is then all there is."""
    if spec is None:
        raise DepthnavError("--image-size goes with --camera-info (the calibration it scales)")
    if from_run is not None:
        raise DepthnavError("--camera-info sets the camera of new scenes; --from-run takes its run's camera")
    camera, line = camera_overrides(spec, size_text)
    cfg = load_config(GenerateConfig, config, camera + list(overrides or []))
    if cfg.renderer == "analytic" and not cfg.camera.level:
        AnalyticDepthRenderer(cfg.robot, cfg.camera, 0)  # its one-line refusal of a tilted camera
    return camera, line
