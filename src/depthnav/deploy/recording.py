"""Depth images recorded by a real robot: ROS 1 ``.bag`` files and ROS 2 bags (``.db3`` or
``.mcap``, or their directory) read with the pure-Python ``rosbags`` library, no ROS install,
and `depthnav predict RECORDING` (:func:`run_recording`, called by :mod:`depthnav.deploy.predict`).

Each sensor_msgs/Image on the chosen topic becomes one frame in the model's image format:

- encodings ``16UC1`` (uint16 millimetres, 0 = no return) and ``32FC1`` (float32 metres, NaN or
  0 = no return), either byte order (``is_bigendian``), rows ``step`` bytes apart;
- resampled (nearest pixel, so no depth is invented across an edge) from the recording's
  intrinsics, those of the bag's sensor_msgs/CameraInfo (the one beside the image topic, else the
  bag's only one) or ``--intrinsics fx,fy,cx,cy``, to the model's: model pixel (v, u) reads the
  recorded pixel on the same ray, u' = cx' + fx' (u - cx) / fx, v' = cy' + fy' (v - cy) / fy
  (z-depth is unchanged: the optical centre is the same). A recording whose field of view does
  not cover the model's is refused;
- returns outside the model's sensor range become no return, as in the simulator.
"""

from __future__ import annotations

import csv
import math
import posixpath
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.config import CameraConfig
from depthnav.deploy.draw import contact_sheet, write_video
from depthnav.deploy.prediction import Prediction, predict_depth, prediction_model
from depthnav.errors import DepthnavError
from depthnav.goal import parse_goal
from depthnav.paths import require_new_file

ROS_EXTRA = "pip install 'depthnav[ros]'"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPE, INFO_TYPE = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
ENCODINGS = ("16UC1", "32FC1")


@dataclass
class Intrinsics:
    """A pinhole camera: focal lengths and principal point in pixels, image size in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 0
    height: int = 0


@dataclass
class Frame:
    stamp_ns: int
    """The message's header stamp, nanoseconds (the bag's receive time when the stamp is 0)."""
    depth: np.ndarray
    """(H, W) float32 z-depth at the model's intrinsics, metres, NaN = no return."""


def is_recording(spec: str) -> bool:
    """Whether ``spec`` names a bag: a .bag/.db3/.mcap file or a ROS 2 bag directory."""
    path = Path(spec)
    return path.suffix in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def parse_intrinsics(text: str) -> Intrinsics:
    """``fx,fy,cx,cy`` in pixels, or a one-line error."""
    try:
        fx, fy, cx, cy = (float(v) for v in text.split(","))
    except ValueError:
        raise DepthnavError(f"--intrinsics {text!r} must be four numbers fx,fy,cx,cy in pixels") from None
    if not (fx > 0 and fy > 0 and all(math.isfinite(v) for v in (cx, cy))):
        raise DepthnavError(f"--intrinsics {text!r}: fx and fy must be positive pixels, cx and cy finite")
    return Intrinsics(fx, fy, cx, cy)


def read_frames(spec: str, topic: str | None, camera: CameraConfig,
                intrinsics: Intrinsics | None = None) -> tuple[list[Frame], str, str]:
    """Every depth frame of ``topic`` in the bag ``spec``, resampled to ``camera``.

    Returns:
        (frames, topic, where the intrinsics came from) for the report.
    """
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
            images = sorted({c.topic for c in reader.connections if c.msgtype == IMAGE_TYPE})
            if topic is None:
                if len(images) != 1:
                    raise DepthnavError(f"{spec} holds {len(images)} image topics ({', '.join(images) or 'none'}); "
                                        "choose one with --topic")
                topic = images[0]
            if topic not in images:
                raise DepthnavError(f"{spec} has no image topic {topic}; its image topics: "
                                    f"{', '.join(images) or 'none'}")
            source = _intrinsics(reader, topic, intrinsics, spec)
            connections = [c for c in reader.connections if c.topic == topic]
            frames = [_frame(reader.deserialize(raw, conn.msgtype), stamp, source, camera, spec)
                      for conn, stamp, raw in reader.messages(connections=connections)]
    except DepthnavError:
        raise
    except Exception as exc:  # rosbags' own errors, and struct, OS and decoding errors of a damaged file
        why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise DepthnavError(f"{spec} is not a readable ROS bag ({why}); check the file, or record it again") from None
    if not frames:
        raise DepthnavError(f"{spec} holds no messages on {topic}")
    where = "--intrinsics" if intrinsics is not None else "the bag's camera_info"
    return frames, topic, where


def _intrinsics(reader: Any, topic: str, given: Intrinsics | None, spec: str) -> Intrinsics:
    """The recording's intrinsics: ``given``, else the CameraInfo beside ``topic``, else the only one."""
    if given is not None:
        return given
    infos = sorted({c.topic for c in reader.connections if c.msgtype == INFO_TYPE})
    beside = posixpath.join(posixpath.dirname(topic), "camera_info")
    chosen = beside if beside in infos else infos[0] if len(infos) == 1 else None
    if chosen is None:
        found = f"it has {', '.join(infos)}" if infos else "it has none"
        raise DepthnavError(f"{spec} has no camera_info for {topic} ({found}); give the recording's intrinsics "
                            "with --intrinsics fx,fy,cx,cy")
    connections = [c for c in reader.connections if c.topic == chosen]
    for conn, _, raw in reader.messages(connections=connections):
        info = reader.deserialize(raw, conn.msgtype)
        k = np.asarray(getattr(info, "k", None) if hasattr(info, "k") else info.K, dtype=np.float64)
        if k.size == 9 and k[0] > 0 and k[4] > 0:
            return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(info.width), int(info.height))
    raise DepthnavError(f"{spec}: {chosen} holds no usable camera matrix K; give --intrinsics fx,fy,cx,cy")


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


def resample(depth: np.ndarray, source: Intrinsics, camera: CameraConfig, spec: str) -> np.ndarray:
    """``depth`` at ``source`` intrinsics -> (camera.height, camera.width) at the model's, nearest pixel."""
    h, w = depth.shape
    u = source.cx + source.fx * (np.arange(camera.width) - camera.cx) / camera.fx
    v = source.cy + source.fy * (np.arange(camera.height) - camera.cy) / camera.fy
    # The model's outermost pixel edges must fall inside the recorded image.
    edges_u = source.cx + source.fx * (np.array([-0.5, camera.width - 0.5]) - camera.cx) / camera.fx
    edges_v = source.cy + source.fy * (np.array([-0.5, camera.height - 0.5]) - camera.cy) / camera.fy
    slack = 1e-6
    if edges_u[0] < -0.5 - slack or edges_u[1] > w - 0.5 + slack or edges_v[0] < -0.5 - slack \
            or edges_v[1] > h - 0.5 + slack:
        fov = 2 * math.degrees(math.atan(camera.width / 2 / camera.fx))
        theirs = 2 * math.degrees(math.atan(w / 2 / source.fx))
        raise DepthnavError(f"{spec}: the recording's field of view ({w}x{h} px, fx {source.fx:g}: {theirs:.0f} deg "
                            f"wide) does not cover the model's ({camera.width}x{camera.height}, {fov:.0f} deg); "
                            "check --intrinsics or the camera_info")
    cols = np.clip(np.floor(u + 0.5).astype(np.int64), 0, w - 1)
    rows = np.clip(np.floor(v + 0.5).astype(np.int64), 0, h - 1)
    return np.ascontiguousarray(depth[rows[:, None], cols[None, :]])


def _frame(msg: Any, received: int, source: Intrinsics, camera: CameraConfig, spec: str) -> Frame:
    depth = decode(msg, spec)
    if source.width and source.height and (source.width, source.height) != (depth.shape[1], depth.shape[0]):
        raise DepthnavError(f"{spec}: the images are {depth.shape[1]}x{depth.shape[0]} but the camera_info says "
                            f"{source.width}x{source.height}; give --intrinsics for the images")
    out = resample(depth, source, camera, spec)
    with np.errstate(invalid="ignore"):
        out[~((out >= camera.min_range) & (out <= camera.max_range))] = np.nan
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return Frame(stamp or int(received), out.astype(np.float32))


@dataclass
class RecordingOptions:
    """What `predict` does with a ROS bag: the topic, the recording's intrinsics when the bag has
    no camera_info, and the outputs (per-frame CSV, contact sheet, video)."""

    topic: str | None = None
    intrinsics: str | None = None
    """``fx,fy,cx,cy`` of the recorded images, pixels."""
    csv: Path | None = None
    video: Path | None = None

    def given(self) -> bool:
        return any(v is not None for v in vars(self).values())


def run_recording(model_path: Path, spec: str, top_k: int, goal: str | None, sigma: float, threads: int,
                  png: Path | None, opts: RecordingOptions) -> str:
    """`depthnav predict RECORDING`: every frame of the bag's depth topic ranked by the model;
    one CSV row per frame (time, the top-k angles and confidences, the to-goal choice when a goal
    is given), a contact sheet (``png``) and a video (``video``) with the confidence fans."""
    if opts.csv is None and png is None and opts.video is None:
        raise DepthnavError(f"{spec} is a recording: say where its per-frame predictions go with --csv FILE.csv "
                            "(and --png for a contact sheet, --video FILE.gif for a video)")
    inputs = (model_path, Path(spec))
    for path, option, suffixes in ((opts.csv, "--csv", (".csv",)), (png, "--png", (".png",)),
                                   (opts.video, "--video", (".gif", ".mp4"))):
        if path is not None:
            require_new_file(path, option, suffixes, inputs)
    target = parse_goal(goal) if goal is not None else None
    model = prediction_model(model_path, top_k, target, sigma, threads)
    camera = model.embodiment.camera
    given = parse_intrinsics(opts.intrinsics) if opts.intrinsics is not None else None
    frames, topic, where = read_frames(spec, opts.topic, camera, given)
    predictions = [predict_depth(model, f.depth, f"{spec}@{f.stamp_ns}", top_k, target, sigma, warn=False)
                   for f in frames]
    start = frames[0].stamp_ns
    stamps = [(f.stamp_ns - start) / 1e9 for f in frames]
    lines = [f"{spec}: {len(frames)} frames of {topic}, resampled to the model's {camera.width}x{camera.height} "
             f"with intrinsics from {where}"]
    if opts.csv is not None:
        _write_frames_csv(opts.csv, frames, stamps, predictions)
        lines.append(f"per-frame predictions written to {opts.csv}")
    images = [f.depth for f in frames]
    if png is not None:
        contact_sheet(predictions, images, stamps, camera, png)
        lines.append(f"contact sheet drawn to {png}")
    if opts.video is not None:
        write_video(predictions, images, stamps, camera, opts.video)
        lines.append(f"video written to {opts.video}")
    return "\n".join(lines)


def _write_frames_csv(path: Path, frames: list[Frame], stamps: list[float], predictions: list[Prediction]) -> None:
    """One row per frame: index, stamp (ns and s from the first), the top-k angles (rad) and
    confidences, and the to-goal candidates when a goal was given; written whole, then renamed."""
    k = len(predictions[0].top)
    header = ["frame", "stamp_ns", "time_s"] + [f"{c}{r + 1}" for r in range(k) for c in ("angle", "confidence")]
    if predictions[0].to_goal is not None:
        header += ["to_goal_angles"]
    tmp = path.with_name(path.name + ".partial")
    try:
        with open(tmp, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(header)
            for i, (frame, t, p) in enumerate(zip(frames, stamps, predictions)):
                row: list = [i, frame.stamp_ns, f"{t:.6f}"]
                for j in p.top:
                    row += [f"{p.angles[j]:.6f}", f"{p.confidence[j]:.6f}" if p.confidence is not None else ""]
                if p.to_goal is not None:
                    row.append(" ".join(f"{p.angles[j]:.6f}" for j in p.to_goal))
                writer.writerow(row)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise DepthnavError(f"cannot write {path} ({exc.strerror}); choose a writable --csv path") from None
