"""A simulated recording of your own camera: depth frames rendered at the calibration's full
resolution and mount, written as a ROS 2 bag the way a driver publishes them (16UC1 millimetres
on ``/camera/depth/image_raw``, sensor_msgs/CameraInfo beside it), to try `depthnav predict`
before the robot exists.

    python -m depthnav.generate.sim_bag --camera-info configs/cameras/d435.yaml \\
        --set camera.mount_z=0.4 --set camera.pitch=0.1745 --frames 20 --out data/robot/d435_bag

The robot drives straight ahead at 0.5 m/s through one scene of the generation config's family
(drawn from ``--seed`` by the test split's stream), one frame every 0.1 s; the raycast renderer
draws it (any intrinsics and tilt).
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Iterable, Iterator, NoReturn

import numpy as np

from depthnav.camera_info import CameraInfo, camera_settings, read_camera_info
from depthnav.config import GenerateConfig, load_config
from depthnav.errors import DepthnavError, Terminated, os_error_line, signal_name
from depthnav.paths import require_writable
from depthnav.rng import generator
from depthnav.scene import sample_obstacles, sample_solids
from depthnav.sensor import scene_renderer

IMAGE_TOPIC, INFO_TOPIC = "/camera/depth/image_raw", "/camera/depth/camera_info"
FRAME_PERIOD = 0.1
"""Seconds between frames."""
SPEED = 0.5
"""The robot's forward speed, m/s."""


def full_size_config(info: CameraInfo, overrides: list[str]) -> GenerateConfig:
    """The generation config with the calibration's own intrinsics at its own size, then ``overrides``."""
    camera = [f"camera.{k}={v!r}" for k, v in camera_settings(info, (info.width, info.height)).items()]
    return load_config(GenerateConfig, None, camera + ["renderer=raycast", *overrides])


def render_frames(cfg: GenerateConfig, frames: int, seed: int) -> Iterator[np.ndarray]:
    """Each (H, W) float32 frame, metres, along the straight drive (NaN = no return), one at a
    time: a recording of many full-size frames is never held whole."""
    rng = generator("scene/test", seed, 0)
    mixed = cfg.scene.family == "mixed"
    scene = sample_solids(cfg.scene, cfg.robot, rng)[0] if mixed else sample_obstacles(cfg.scene, cfg.robot, rng)
    renderer = scene_renderer("raycast", cfg.robot, cfg.camera, cfg.scene)
    try:
        for i in range(frames):
            yield renderer.render(scene, (SPEED * FRAME_PERIOD * i, 0.0, 0.0))
    finally:
        renderer.close()


def write_bag(out: Path, depth: Iterable[np.ndarray], info: CameraInfo) -> None:
    """The frames ``depth`` ((H, W) metres each) as a ROS 2 bag (mcap) at ``out``: 16UC1 frames and
    their CameraInfo, made in ``OUT.partial`` and moved into place once complete (removed after
    an error or an interrupt)."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DepthnavError("writing a bag needs rosbags: pip install 'depthnav[ros]'") from None
    ts = get_typestore(Stores.ROS2_HUMBLE)
    aside = out.with_name(out.name + ".partial")  # the bag is made inside, named as it will be
    shutil.rmtree(aside, ignore_errors=True)
    aside.mkdir()
    try:
        _write_frames(Writer(aside / out.name, version=9, storage_plugin=StoragePlugin.MCAP), ts, depth, info)
        (aside / out.name).replace(out)
    finally:
        shutil.rmtree(aside, ignore_errors=True)


def _write_frames(writer: Any, ts: Any, depth: Iterable[np.ndarray], info: CameraInfo) -> None:
    """Each frame of ``depth`` (metres) and a CameraInfo beside it, with ``writer`` (rosbags' ROS 2 writer)."""
    Image, Info = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
    k = np.array([info.fx, 0, info.cx, 0, info.fy, info.cy, 0, 0, 1], dtype=np.float64)
    p = np.array([info.fx, 0, info.cx, 0, 0, info.fy, info.cy, 0, 0, 0, 1, 0], dtype=np.float64)
    d = np.asarray(info.distortion or (0.0,) * 5, dtype=np.float64)
    with writer:
        image_conn = writer.add_connection(IMAGE_TOPIC, Image.__msgtype__, typestore=ts)
        info_conn = writer.add_connection(INFO_TOPIC, Info.__msgtype__, typestore=ts)
        for i, metres in enumerate(depth):
            frame = np.nan_to_num(np.round(metres * 1000.0), nan=0.0).astype("<u2")
            ns = 1_000_000_000 + int(round(i * FRAME_PERIOD * 1e9))
            head = Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                          frame_id="camera_depth_optical_frame")
            cal = Info(header=head, height=info.height, width=info.width, distortion_model=info.distortion_model
                       or "plumb_bob", d=d, k=k, r=np.eye(3).ravel(), p=p, binning_x=0, binning_y=0, roi=roi)
            writer.write(info_conn, ns, ts.serialize_cdr(cal, Info.__msgtype__))
            msg = Image(header=head, height=info.height, width=info.width, encoding="16UC1", is_bigendian=0,
                        step=info.width * 2, data=frame.reshape(-1).view(np.uint8))
            writer.write(image_conn, ns, ts.serialize_cdr(msg, Image.__msgtype__))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, as every depthnav error
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated()


def main(argv: list[str]) -> int:
    parser = _Parser(prog="python -m depthnav.generate.sim_bag", description=__doc__.split("\n\n")[0])
    parser.add_argument("--camera-info", required=True, help="CameraInfo YAML or BAG:TOPIC")
    parser.add_argument("--set", dest="sets", action="append", default=[], help="config override, e.g. camera.pitch=0.1745")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the bag directory to write")
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()  # signals are set there only
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        if not 1 <= args.frames <= 10_000:
            raise DepthnavError(f"--frames must be in 1..10000; got {args.frames}")
        if args.seed < 0:
            raise DepthnavError(f"--seed must be a non-negative integer; got {args.seed}")
        if args.out.exists():
            raise DepthnavError(f"{args.out} exists; choose a new --out (nothing was written)")
        require_writable(args.out, "--out")
        info = read_camera_info(args.camera_info)
        cfg = full_size_config(info, args.sets)
        write_bag(args.out, render_frames(cfg, args.frames, args.seed), info)
    except DepthnavError as exc:  # ConfigError included
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, and SIGTERM raised as Terminated
        print(f"interrupted ({signal_name(exc)}): nothing was written to {args.out}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    print(f"wrote {args.frames} frames of {info.width}x{info.height} to {args.out} ({IMAGE_TOPIC}, {INFO_TOPIC})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
