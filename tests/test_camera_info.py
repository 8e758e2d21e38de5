"""`depthnav generate --camera-info`: a real camera's calibration read from each form a user has
it, scaled to the training size by the pixel-centre rule, and bad files refused in one line."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from conftest import ROOT, TINY, assert_one_line_error, cli
from depthnav.camera_info import CameraInfo, camera_settings, parse_size, read_camera_info

D435 = ROOT / "configs" / "cameras" / "d435.yaml"


def test_the_camera_calibration_yaml_reads_as_written():
    info = read_camera_info(str(D435))
    assert (info.width, info.height, info.fx, info.fy, info.cx, info.cy) == (640, 480, 615.3, 615.5, 320.6, 240.2)
    assert info.distortion_model == "plumb_bob" and not info.distorted


def test_an_echoed_message_reads_the_same(tmp_path):
    echo = tmp_path / "info.yaml"
    echo.write_text(yaml.safe_dump({"header": {"frame_id": "camera_depth_optical_frame"}, "height": 480, "width": 640,
                                    "distortion_model": "plumb_bob", "d": [0.23, -0.1, 0.0, 0.0, 0.0],
                                    "k": [615.3, 0, 320.6, 0, 615.5, 240.2, 0, 0, 1]}))
    info = read_camera_info(str(echo))
    assert (info.fx, info.fy, info.cx, info.cy) == (615.3, 615.5, 320.6, 240.2) and info.distorted


def test_scaling_keeps_every_pixel_edge_on_the_same_ray():
    info = CameraInfo(640, 480, 615.3, 615.5, 320.6, 240.2)
    cam = camera_settings(info, (160, 120))
    assert cam["fx"] == pytest.approx(615.3 / 4) and cam["fy"] == pytest.approx(615.5 / 4)
    # The image's outer edges (u = -0.5 and W - 0.5) look along the same rays at both sizes.
    for edge, scaled in ((-0.5, -0.5), (639.5, 159.5)):
        assert (edge - info.cx) / info.fx == pytest.approx((scaled - cam["cx"]) / cam["fx"])
    assert parse_size(None, info) == (160, 120)
    assert parse_size(None, CameraInfo(848, 480, 420.0, 420.0, 424.0, 240.0)) == (141, 80)
    assert parse_size("320x240", info) == (320, 240)


def test_a_bag_topic_reads_its_first_camera_info(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Info, Header, Time = ts.types["sensor_msgs/msg/CameraInfo"], ts.types["std_msgs/msg/Header"], \
        ts.types["builtin_interfaces/msg/Time"]
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
    msg = Info(Header(Time(1, 0), "cam"), 480, 640, "plumb_bob", np.zeros(5), np.array([600.0, 0, 319.5, 0, 601.0,
               239.5, 0, 0, 1]), np.eye(3).ravel(), np.zeros(12), 0, 0, roi)
    bag = tmp_path / "bag"
    with Writer(bag, version=8) as writer:
        conn = writer.add_connection("/camera/depth/camera_info", Info.__msgtype__, typestore=ts)
        writer.write(conn, 1, ts.serialize_cdr(msg, Info.__msgtype__))
    info = read_camera_info(f"{bag}:/camera/depth/camera_info")
    assert (info.width, info.height, info.fx, info.fy, info.cx, info.cy) == (640, 480, 600.0, 601.0, 319.5, 239.5)
    with pytest.raises(Exception, match="no CameraInfo topic /other"):
        read_camera_info(f"{bag}:/other")


def test_generate_takes_the_camera_from_the_calibration(tmp_path):
    out = tmp_path / "d435.h5"
    proc = cli("generate", "--config", str(TINY), "--samples", "4", "--camera-info", str(D435), "--out", str(out),
               "--set", "camera.mount_z=0.4")
    assert proc.returncode == 0, proc.stderr
    assert "640x480 fx 615.3" in proc.stderr and "-> 160x120" in proc.stderr
    with h5py.File(out) as f:
        camera = yaml.safe_load(f.attrs["config"])["camera"]
        assert f["depth"].shape == (4, 120, 160)
    assert camera["fx"] == pytest.approx(153.825) and camera["cx"] == pytest.approx((320.6 + 0.5) / 4 - 0.5)
    assert camera["mount_z"] == 0.4


@pytest.mark.parametrize("content, args, pattern", [
    (None, ["--camera-info", "missing.yaml"], "neither a file nor BAG:TOPIC"),
    ("just text", [], "holds no CameraInfo mapping"),
    ("image_width: 640\nimage_height: 480\n", [], "no usable camera matrix"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {data: [600, 0, 900, 0, 600, 240, 0, 0, 1]}\n", [],
     "principal point (900, 240) lies outside"),
    (D435, ["--image-size", "1280x960"], "at most the calibration's 640x480"),
    (D435, ["--image-size", "big"], "must be WIDTHxHEIGHT"),
    (None, ["--image-size", "160x120"], "--image-size goes with --camera-info"),
    ("image_width: 640.5\nimage_height: 480\ncamera_matrix: {data: [600, 0, 320, 0, 600, 240, 0, 0, 1]}\n", [],
     "its sizes are not whole numbers"),
    # Refusals that follow from the scaled camera or the other settings come before the camera
    # line, so they are the only line.
    (D435, ["--image-size", "8x6"], "--image-size 8x6 must be at least 16x16"),
    (D435, ["--set", "camera.pitch=0.2"], "the analytic renderer draws level cameras only"),
    (D435, ["--set", "camera.pitch=abc", "--renderer", "raycast"], "camera.pitch must be a number"),
    ("image_width: 100000\nimage_height: 100000\ncamera_matrix: {data: [615, 0, 50000, 0, 615, 50000, 0, 0, 1]}\n",
     [], "fx 615, fy 615 give its 100000x100000 frames a field of view of 178.6 x 178.6 deg, wider than the 170 deg"),
    # Refused as the calibration is read, before it is scaled: fx = 1 sees nearly 180 deg, and a
    # principal point in a corner with a tiny focal length puts one edge nearly 90 deg off axis
    # while the whole field of view stays under 170 deg (scaled to 160x120 it passed before).
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {data: [1, 0, 319.5, 0, 1, 239.5, 0, 0, 1]}\n", [],
     "fx 1, fy 1 give its 640x480 frames a field of view of 179.6 x 179.5 deg, wider than the 170 deg"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {data: [1, 0, 2, 0, 1, 2, 0, 0, 1]}\n", [],
     "put the right edge of its 640x480 frames 89.9 deg off the optical axis"),
])
def test_bad_calibrations_are_one_line_errors(tmp_path, content, args, pattern):
    path = tmp_path / "camera.yaml"
    if isinstance(content, Path):
        path = content
    elif content is not None:
        path.write_text(content)
    extra = ["--camera-info", str(path)] if content is not None else []
    proc = cli("generate", "--config", str(TINY), "--samples", "2", "--out", str(tmp_path / "x.h5"), *extra, *args)
    assert_one_line_error(proc, pattern)
    assert not (tmp_path / "x.h5").exists()


def test_a_bag_named_without_its_topic_is_told_how_to_name_it(tmp_path):
    bag = tmp_path / "rec"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    proc = cli("generate", "--config", str(TINY), "--samples", "2", "--out", str(tmp_path / "x.h5"),
               "--camera-info", str(bag))
    assert_one_line_error(proc, f"is a bag: name its CameraInfo topic after a colon, e.g. {bag}:/camera/depth/camera_info")


def test_a_pinhole_camera_wider_than_170_degrees_is_refused():
    from depthnav.config import CameraConfig
    from depthnav.errors import ConfigError

    CameraConfig(fx=12.3, fy=12.3).validate("camera.")  # 160 x 157 deg: wide, still a pinhole camera
    with pytest.raises(ConfigError, match=r"camera.fx, fy \(0.01, 138.565\) give a field of view of horizontal 180.0 "
                                          r"deg, wider than the 170 deg"):
        CameraConfig(fx=0.01).validate("camera.")
