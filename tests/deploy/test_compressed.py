"""compressedDepth recordings: sensor_msgs/CompressedImage messages encoded here as
compressed_depth_image_transport does (a 12-byte header, int32 format and float32 depthQuantA,
depthQuantB, then a 16-bit PNG: millimetres for 16UC1, quantised inverse depth for 32FC1), in
ROS 1 and ROS 2 bags written with rosbags' own writers beside a colour topic, read back and ranked
as the same images given as .npy files."""

from __future__ import annotations

import csv
import io
import math
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from depthnav.deploy.bag import info_beside
from depthnav.deploy.compressed import decode_compressed, depth_format
from depthnav.deploy.predict import predict
from depthnav.deploy.predict import run as run_predict
from depthnav.deploy.recording import RecordingOptions
from depthnav.errors import DepthnavError

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

DEPTH_TOPIC = "/camera/depth/image_raw/compressedDepth"
INFO_TOPIC = "/camera/depth/camera_info"
COLOUR_TOPIC = "/camera/color/image_raw/compressed"
QUANTISATION, DEPTH_MAX = 100.0, 10.0
"""The transport's defaults: depth_quantization and depth_max (metres)."""


def quant() -> tuple[float, float]:
    a = QUANTISATION * (QUANTISATION + 1.0)
    return a, 1.0 - a / DEPTH_MAX


def _png(values: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(values.astype(np.uint16)).save(out, format="PNG")
    return out.getvalue()


def encode(depth: np.ndarray, encoding: str, header: bool = True) -> bytes:
    """compressedDepth data of (H, W) metres (NaN = no return), as the transport writes it."""
    if encoding == "16UC1":
        values, a, b = np.nan_to_num(np.round(depth * 1000.0), nan=0.0), 0.0, 0.0
    else:
        a, b = quant()
        with np.errstate(invalid="ignore", divide="ignore"):
            keep = np.isfinite(depth) & (depth > 0) & (depth < DEPTH_MAX)
            values = np.where(keep, np.round(a / np.where(keep, depth, 1.0) + b), 0.0)
    return (struct.pack("<iff", 0, a, b) if header else b"") + _png(values)


def decoded(depth: np.ndarray, encoding: str) -> np.ndarray:
    """What a reader must get back from :func:`encode`: millimetres, or the quantised inverse."""
    if encoding == "16UC1":
        return (np.round(depth * 1000.0) / 1000.0).astype(np.float32)
    a, b = quant()
    q = np.round(a / depth + b)
    return (a / (q - b)).astype(np.float32)


@pytest.mark.parametrize(("encoding", "header", "fmt"), [("16UC1", True, "16UC1; compressedDepth png"),
                                                         ("16UC1", False, "16UC1; compressedDepth"),
                                                         ("32FC1", True, "32FC1; compressedDepth png"),
                                                         ("32FC1", True, "32FC1; compressedDepth")])
def test_compressed_depth_decodes_to_metres(images, encoding, header, fmt):
    depth = images[0].copy()
    depth[:3, :5] = np.nan  # no return
    msg = SimpleNamespace(format=fmt, data=np.frombuffer(encode(depth, encoding, header), np.uint8))
    got = decode_compressed(msg, "rec.bag")
    want = decoded(depth, encoding)
    assert np.isnan(got[:3, :5]).all() and np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got, want, rtol=1e-6, equal_nan=True)
    assert np.nanmax(np.abs(got - depth)) < (1e-3 if encoding == "16UC1" else 0.002)  # the quantisation's size


def test_formats_other_than_compressed_depth_png_are_refused(images):
    assert depth_format("jpeg") is None and depth_format("bgr8; jpeg compressed bgr8") is None
    assert depth_format("32FC1; compressedDepth rvl").codec == "rvl"
    data = np.frombuffer(encode(images[0], "16UC1"), np.uint8)
    with pytest.raises(DepthnavError, match="codec 'rvl' is not supported .* republish it with the png codec"):
        decode_compressed(SimpleNamespace(format="16UC1; compressedDepth rvl", data=data), "r.bag")
    with pytest.raises(DepthnavError, match="'jpeg' is not compressedDepth"):
        decode_compressed(SimpleNamespace(format="jpeg", data=data), "r.bag")
    with pytest.raises(DepthnavError, match="holds no PNG"):
        decode_compressed(SimpleNamespace(format="16UC1; compressedDepth png", data=data[20:]), "r.bag")
    no_header = np.frombuffer(encode(images[0], "32FC1", header=False), np.uint8)
    with pytest.raises(DepthnavError, match="has no header"):
        decode_compressed(SimpleNamespace(format="32FC1; compressedDepth png", data=no_header), "r.bag")


@pytest.mark.parametrize("a, b", [(0.0, 0.0), (math.nan, math.nan), (-10100.0, 1011.0), (math.inf, 0.0)])
def test_a_32fc1_header_without_a_usable_quantisation_is_refused(images, a, b):
    # Read as it is, depthQuantA 0 makes every frame no return; a NaN makes it NaN: empty frames, silently.
    png = encode(images[0], "32FC1")[12:]
    msg = SimpleNamespace(format="32FC1; compressedDepth png", data=np.frombuffer(struct.pack("<iff", 0, a, b) + png,
                                                                                 np.uint8))
    with pytest.raises(DepthnavError, match=r"header gives no usable depth quantisation \(depthQuantA .*; the "
                                            r"transport writes A > 0\)"):
        decode_compressed(msg, "r.bag")


def test_the_camera_info_beside_a_transport_topic():
    assert info_beside(DEPTH_TOPIC) == INFO_TOPIC
    assert info_beside("/camera/depth/image_raw") == INFO_TOPIC
    assert info_beside("/cam/image_rect_raw/compressed") == "/cam/camera_info"


def write_compressed_bag(path: Path, frames: np.ndarray, encoding: str, ros: int = 1, fmt: str | None = None,
                         depth_topics: tuple[str, ...] = (DEPTH_TOPIC,)) -> Path:
    """A bag of ``frames`` (N, H, W) metres as compressedDepth on each of ``depth_topics``, a
    CameraInfo on INFO_TOPIC and a JPEG colour topic."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    Compressed, Info = ts.types["sensor_msgs/msg/CompressedImage"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    Roi = ts.types["sensor_msgs/msg/RegionOfInterest"]
    serialize = ts.serialize_ros1 if ros == 1 else ts.serialize_cdr
    upper = ros == 1
    mats = {("K" if upper else "k"): np.array([138.565, 0, 69.5, 0, 138.565, 59.5, 0, 0, 1.0]),
            ("D" if upper else "d"): np.zeros(5), ("R" if upper else "r"): np.eye(3).ravel(),
            ("P" if upper else "p"): np.zeros(12)}
    jpeg = io.BytesIO()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(jpeg, format="JPEG")
    n, h, w = frames.shape
    with Writer1(path) if ros == 1 else Writer2(path, version=9) as writer:
        conns = {t: writer.add_connection(t, Compressed.__msgtype__, typestore=ts)
                 for t in (*depth_topics, COLOUR_TOPIC)}
        info = writer.add_connection(INFO_TOPIC, Info.__msgtype__, typestore=ts)
        for i in range(n):
            stamp = 1_000_000_000 * (10 + i)
            head = Header(stamp=Time(sec=10 + i, nanosec=0), frame_id="camera", **({"seq": i} if upper else {}))
            msg = Info(header=head, height=h, width=w, distortion_model="plumb_bob", binning_x=0, binning_y=0,
                       roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **mats)
            writer.write(info, stamp, serialize(msg, Info.__msgtype__))
            for topic in depth_topics:
                data = np.frombuffer(encode(frames[i], encoding), np.uint8)
                msg = Compressed(header=head, format=fmt or f"{encoding}; compressedDepth png", data=data)
                writer.write(conns[topic], stamp, serialize(msg, Compressed.__msgtype__))
            msg = Compressed(header=head, format="jpeg", data=np.frombuffer(jpeg.getvalue(), np.uint8))
            writer.write(conns[COLOUR_TOPIC], stamp, serialize(msg, Compressed.__msgtype__))
    return path


@pytest.mark.parametrize(("ros", "encoding"), [(1, "16UC1"), (1, "32FC1"), (2, "16UC1"), (2, "32FC1")])
def test_a_compressed_depth_bag_ranks_as_the_same_images_given_as_npy(tmp_path, model, images, ros, encoding):
    bag = write_compressed_bag(tmp_path / ("rec.bag" if ros == 1 else "rec"), images, encoding, ros)
    out = tmp_path / "frames.csv"
    report = run_predict(model, str(bag), 5, None, 0.3, None, recording=RecordingOptions(csv=out))
    assert f"3 frames of {DEPTH_TOPIC}" in report and f"intrinsics from {INFO_TOPIC}" in report
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for i, (row, image) in enumerate(zip(rows, images)):
        npy = tmp_path / f"f{i}.npy"
        np.save(npy, decoded(image, encoding))
        want = predict(model, str(npy))[0]
        assert [float(row[f"confidence{r + 1}"]) for r in range(5)] == pytest.approx(want.confidence[want.top],
                                                                                    abs=2e-6)


def test_compressed_topics_that_are_not_png_depth_are_refused_or_left_out(tmp_path, model, images):
    out = tmp_path / "x.csv"

    def refuse(bag: Path, pattern: str, topic: str | None = None) -> None:
        with pytest.raises(DepthnavError, match=pattern):
            run_predict(model, str(bag), 5, None, 0.3, None, recording=RecordingOptions(topic=topic, csv=out))
        assert not out.exists()

    rvl = write_compressed_bag(tmp_path / "rvl.bag", images[:1], "16UC1", fmt="16UC1; compressedDepth rvl")
    refuse(rvl, "codec 'rvl' is not supported")
    two = write_compressed_bag(tmp_path / "two.bag", images[:1], "16UC1",
                               depth_topics=(DEPTH_TOPIC, "/camera/aligned_depth/image_raw/compressedDepth"))
    refuse(two, rf"holds 2 depth image topics \(/camera/aligned_depth/image_raw/compressedDepth, {DEPTH_TOPIC}\) "
                rf"\(left out, not depth: {COLOUR_TOPIC}\); choose one with --topic")
    refuse(two, "CompressedImage format 'jpeg' is not compressedDepth", topic=COLOUR_TOPIC)
    refuse(two, f"has no image topic /nope; its depth image topics: .* \\(left out, not depth: {COLOUR_TOPIC}\\)",
           topic="/nope")
