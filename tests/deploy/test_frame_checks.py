"""Meaningless input to `depthnav predict` refused or skipped, never ranked: intrinsics no pinhole
camera has (a field of view near 180 deg, an edge nearly 90 deg off axis, a principal point
outside the frame), a frame of another size than the intrinsics given with it, and ROS bags whose
bytes were damaged after they were written (a real bag written by rosbags' own writer, then bytes
of one image message overwritten in the file: its height, step, width, encoding, byte order,
data length or payload), each run through the real CLI."""

from __future__ import annotations

import csv
import io
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from PIL import Image

from conftest import assert_one_line_error, cli
from depthnav.deploy.depth_image import FrameError, check_depths, decode_image

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TOPIC, INFO = "/camera/depth/image_raw", "/camera/depth/camera_info"
COMPRESSED = TOPIC + "/compressedDepth"
F, CX, CY = 138.565, 69.5, 59.5
"""The model camera's intrinsics (140x120), pixels."""
MODEL_K = f"{F},{F},{CX},{CY}"
FRAME_ID = "camera"
QUANT_A = 100.0 * 101.0
QUANT_B = 1.0 - QUANT_A / 10.0
"""compressed_depth_image_transport's default depthQuantA, depthQuantB (depth_max 10 m)."""


def _png(values: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(values.astype(np.uint16)).save(out, format="PNG")
    return out.getvalue()


def _payload(frame: np.ndarray, encoding: str, compressed: bool) -> bytes:
    """The message data of ``frame`` (metres, NaN = no return) in ``encoding``."""
    if compressed:
        if encoding == "16UC1":
            values = np.nan_to_num(np.round(frame * 1000), nan=0)
        else:
            values = np.where(np.isnan(frame), 0, np.round(QUANT_A / np.nan_to_num(frame, nan=1.0) + QUANT_B))
        return struct.pack("<iff", 0, QUANT_A, QUANT_B) + _png(values)
    if encoding == "32FC1":
        return frame.astype("<f4").tobytes()
    return np.nan_to_num(np.round(frame * 1000), nan=0).astype("<u2").tobytes()


def write_bag(path: Path, frames: list[np.ndarray], encoding: str = "32FC1", ros: int = 1, info: bool = True,
              k: tuple[float, float, float, float] = (F, F, CX, CY), info_size: tuple[int, int] | None = None,
              compressed: bool = False, layout: dict[int, dict] | None = None) -> list[bytes]:
    """A bag at ``path`` of ``frames`` (each (H, W) metres; sizes may differ) on TOPIC (COMPRESSED
    when ``compressed``), with a CameraInfo on INFO before each when ``info`` (K from ``k``, of size
    ``info_size`` (width, height) or the first frame's); ``layout``: Image fields written as given
    for some messages (index -> fields). Returns each image message's serialized bytes."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    Img, Info, Comp = (ts.types[f"sensor_msgs/msg/{t}"] for t in ("Image", "CameraInfo", "CompressedImage"))
    Header, Time, Roi = (ts.types[t] for t in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time",
                                                "sensor_msgs/msg/RegionOfInterest"))
    serialize = ts.serialize_ros1 if ros == 1 else ts.serialize_cdr
    width, height = info_size or (frames[0].shape[1], frames[0].shape[0])
    fx, fy, cx, cy = k
    mats = {"K": np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1.0]), "D": np.zeros(5), "R": np.eye(3).ravel(),
            "P": np.zeros(12)}
    mats = mats if ros == 1 else {key.lower(): value for key, value in mats.items()}
    writer = Writer1(path) if ros == 1 else Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    raws = []
    with writer:
        image_type = Comp.__msgtype__ if compressed else Img.__msgtype__
        image_conn = writer.add_connection(COMPRESSED if compressed else TOPIC, image_type, typestore=ts)
        info_conn = writer.add_connection(INFO, Info.__msgtype__, typestore=ts) if info else None
        for i, frame in enumerate(frames):
            stamp = 1_000_000_000 * (100 + i)
            head = Header(stamp=Time(sec=100 + i, nanosec=0), frame_id=FRAME_ID, **({"seq": i} if ros == 1 else {}))
            if info_conn is not None:
                msg = Info(header=head, height=height, width=width, distortion_model="plumb_bob", binning_x=0,
                           binning_y=0, roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **mats)
                writer.write(info_conn, stamp, serialize(msg, Info.__msgtype__))
            data = np.frombuffer(_payload(frame, encoding, compressed), np.uint8)
            if compressed:
                msg = Comp(header=head, format=f"{encoding}; compressedDepth png", data=data)
            else:
                fields = {"height": frame.shape[0], "width": frame.shape[1], "encoding": encoding, "is_bigendian": 0,
                          "step": frame.shape[1] * (4 if encoding == "32FC1" else 2), "data": data}
                fields.update((layout or {}).get(i, {}))
                msg = Img(header=head, **fields)
            raw = bytes(serialize(msg, image_type))
            writer.write(image_conn, stamp, raw)
            raws.append(raw)
    return raws


def offsets(encoding: str = "32FC1") -> dict[str, int]:
    """Byte offsets of a ROS 1 sensor_msgs/Image's fields in its serialization (header: seq,
    stamp, frame_id; then height, width, encoding, is_bigendian, step, data's length and bytes)."""
    at = 4 + 8 + 4 + len(FRAME_ID)
    out = {"height": at, "width": at + 4, "encoding": at + 12}
    out["is_bigendian"] = out["encoding"] + len(encoding)
    out["step"] = out["is_bigendian"] + 1
    out["data_length"] = out["step"] + 4
    out["data"] = out["data_length"] + 4
    return out


def corrupt(path: Path, raw: bytes, edit: Callable[[bytearray], None]) -> None:
    """Overwrite, in the bag file ``path``, the bytes of the message serialized as ``raw`` with
    ``edit``'s change of them (same length: the bag's own records stay intact)."""
    data = path.read_bytes()
    assert data.count(raw) == 1
    changed = bytearray(raw)
    edit(changed)
    assert len(changed) == len(raw) and bytes(changed) != raw
    path.write_bytes(data.replace(raw, bytes(changed)))


def put_u32(field: str, value: int, encoding: str = "32FC1") -> Callable[[bytearray], None]:
    def edit(b: bytearray) -> None:
        at = offsets(encoding)[field]
        b[at:at + 4] = struct.pack("<I", value)
    return edit


def add_u32(field: str, delta: int) -> Callable[[bytearray], None]:
    def edit(b: bytearray) -> None:
        at = offsets()[field]
        b[at:at + 4] = struct.pack("<I", struct.unpack("<I", b[at:at + 4])[0] + delta)
    return edit


def put_bytes(field: str, value: bytes, encoding: str = "32FC1") -> Callable[[bytearray], None]:
    def edit(b: bytearray) -> None:
        at = offsets(encoding)[field]
        b[at:at + len(value)] = value
    return edit


def payload(change: Callable[[np.ndarray], None], encoding: str = "32FC1") -> Callable[[bytearray], None]:
    """An edit of the image data's bytes (as a uint8 array ``change`` alters in place)."""
    def edit(b: bytearray) -> None:
        at = offsets(encoding)["data"]
        data = np.frombuffer(bytes(b[at:]), np.uint8).copy()
        change(data)
        b[at:] = data.tobytes()
    return edit


def flip_all(data: np.ndarray) -> None:
    data ^= 0xFF


def random_bytes(data: np.ndarray) -> None:
    data[:] = np.random.default_rng(7).integers(0, 256, data.size, dtype=np.uint8)


def denormals(data: np.ndarray) -> None:
    data[3::4] = 0  # little-endian float32: the sign and top of the exponent
    data[2::4] &= 0x7F


def huge(data: np.ndarray) -> None:
    data[3::4] = 0x7E  # exponents near float32's largest


def _frame(tmp: Path, shape: tuple[int, int], suffix: str = ".npy") -> str:
    path = tmp / f"frame{suffix}"
    if suffix == ".png":
        Image.fromarray(np.full(shape, 2000, np.uint16)).save(path)
    else:
        np.save(path, np.full(shape, 2.0, np.float32))
    return str(path)


def _ros1(tmp: Path, images: np.ndarray, edit: Callable[[bytearray], None] | None = None, message: int = 1,
          encoding: str = "32FC1", **kw) -> str:
    """A ROS 1 bag of the three images, message ``message`` corrupted by ``edit``."""
    bag = tmp / "rec.bag"
    raws = write_bag(bag, list(images), encoding, **kw)
    if edit is not None:
        corrupt(bag, raws[message], edit)
    return str(bag)


def _all_corrupt(tmp: Path, images: np.ndarray, edits: list[Callable[[bytearray], None]]) -> str:
    """A ROS 1 bag of the images, message i corrupted by ``edits[i]``."""
    bag = tmp / "rec.bag"
    for raw, edit in zip(write_bag(bag, list(images)), edits):
        corrupt(bag, raw, edit)
    return str(bag)


def _info_k_corrupt(tmp: Path, images: np.ndarray) -> str:
    """The first CameraInfo message's fx overwritten with 1.0 (a double) in the file."""
    bag = tmp / "rec.bag"
    write_bag(bag, list(images))
    data = bytearray(bag.read_bytes())
    fx = struct.pack("<d", F)
    at = data.find(fx + struct.pack("<d", 0.0) + struct.pack("<d", CX))
    assert at > 0
    data[at:at + 8] = struct.pack("<d", 1.0)
    bag.write_bytes(bytes(data))
    return str(bag)


def _compressed(tmp: Path, images: np.ndarray, encoding: str, edit: Callable[[bytearray], None]) -> str:
    bag = tmp / "rec.bag"
    raws = write_bag(bag, list(images), encoding, compressed=True)
    corrupt(bag, raws[1], edit)
    return str(bag)


def _png_broken(b: bytearray) -> None:
    middle = len(b) // 2 + 200
    b[middle:middle + 16] = bytes(x ^ 0xFF for x in b[middle:middle + 16])


def _quant_huge(b: bytearray) -> None:
    at = b.find(struct.pack("<iff", 0, QUANT_A, QUANT_B))
    b[at + 4:at + 8] = struct.pack("<f", 1e30)


def _mixed(tmp: Path, images: np.ndarray, odd: np.ndarray, at: int = 1, **kw) -> str:
    frames = list(images)
    frames[at] = odd
    bag = tmp / "rec.bag"
    write_bag(bag, frames, **kw)
    return str(bag)


def _ros2(tmp: Path, images: np.ndarray, layout: dict[int, dict] | None = None,
          frames: list[np.ndarray] | None = None) -> str:
    bag = tmp / "rec2"
    write_bag(bag, frames or list(images), ros=2, layout=layout)
    return str(bag)


@dataclass
class Case:
    """One hostile input: ``make`` builds it and returns the predict arguments before --model;
    refused (``skipped`` None) or ranked with message ``skipped`` skipped; ``pattern``: what the
    refusal or the warning line says."""

    make: Callable[[Path, np.ndarray], list[str]]
    pattern: str
    skipped: int | None = None


def _one(shape: tuple[int, int], intrinsics: str, suffix: str = ".npy") -> Callable[[Path, np.ndarray], list[str]]:
    return lambda tmp, images: [_frame(tmp, shape, suffix), "--intrinsics", intrinsics]


VGA = (480, 640)
WIDE = "a field of view of 179.6 x 179.5 deg, wider than the 170 deg depthnav takes for a pinhole camera"
CASES = {
    # Intrinsics no pinhole camera has.
    "fx_1": Case(_one(VGA, "1,1,319.5,239.5"), f"fx 1, fy 1 give its 640x480 frames {WIDE}"),
    "fx_1_horizontal": Case(_one(VGA, "1,615,319.5,239.5"), "a field of view of 179.6 x 42.6 deg, wider than"),
    "fx_1_corner": Case(_one(VGA, "1,1,0,0"), "put the right edge of its 640x480 frames 89.9 deg off the optical axis"),
    "fx_2_far_corner": Case(_one(VGA, "2,2,639,479"), "put the left edge of its 640x480 frames 89.8 deg off"),
    "fx_1_model_size": Case(_one((120, 140), "1,1,69.5,59.5"), "fx 1, fy 1 give its 140x120 frames a field of view"),
    "fx_0": Case(_one(VGA, "0,615,319.5,239.5"), "fx and fy must be positive pixels"),
    "fx_negative": Case(_one(VGA, "-615,615,319.5,239.5"), "fx and fy must be positive pixels"),
    "fx_nan": Case(_one(VGA, "nan,615,319.5,239.5"), "fx and fy must be positive pixels, cx and cy finite"),
    "cx_inf": Case(_one(VGA, "615,615,inf,239.5"), "cx and cy finite"),
    "cx_beyond": Case(_one(VGA, "615,615,700,239.5"), "principal point (700, 239.5) lies outside its 640x480 frames"),
    "cy_negative": Case(_one(VGA, "615,615,319.5,-10"), "principal point (319.5, -10) lies outside"),
    "not_numbers": Case(_one(VGA, "a,b,c,d"), "must be four numbers fx,fy,cx,cy"),
    "five_numbers": Case(_one(VGA, "615,615,319.5,239.5,640"), "must be four numbers fx,fy,cx,cy"),
    "size_zero": Case(_one(VGA, "615,615,319.5,239.5,0,480"), "the frames' width and height must be positive"),
    "size_fractional": Case(_one(VGA, "615,615,319.5,239.5,640.5,480"), "width,height (whole pixels)"),
    "sized_fx_1": Case(_one(VGA, "1,1,319.5,239.5,640,480"), "'1,1,319.5,239.5,640,480': fx 1, fy 1 give its"),
    # A frame of another size than the intrinsics given with it.
    "frame_larger": Case(_one(VGA, "307.5,307.5,159.5,119.5,320,240"),
                         "frame.npy is 640x480 but --intrinsics gives a 320x240 camera"),
    "png_smaller": Case(_one((240, 320), "615,615,319.5,239.5,640,480", ".png"),
                        "frame.png is 320x240 but --intrinsics gives a 640x480 camera"),
    "model_size_frame": Case(_one((120, 140), f"{MODEL_K},280,240"), "is 140x120 but --intrinsics gives a 280x240"),
    # ROS 1 bags with bytes of image message 1 overwritten in the file: skipped, the others ranked.
    "height": Case(lambda t, i: [_ros1(t, i, put_u32("height", 121))],
                   "an image's data (67200 bytes) is not the 67760 bytes of its 121 rows", 1),
    "height_huge": Case(lambda t, i: [_ros1(t, i, put_u32("height", 0xFFFFFFF0))], "is not the", 1),
    "height_zero": Case(lambda t, i: [_ros1(t, i, put_u32("height", 0))], "an image of 140x0 pixels", 1),
    "step_small": Case(lambda t, i: [_ros1(t, i, put_u32("step", 100))],
                       "step (100 bytes a row) is under its width's 140 x 4 bytes of 32FC1", 1),
    "step_large": Case(lambda t, i: [_ros1(t, i, put_u32("step", 561))], "is not the 67320 bytes", 1),
    "width": Case(lambda t, i: [_ros1(t, i, put_u32("width", 139))],
                  "the image is 139x120 but the camera_info (/camera/depth/camera_info) says 140x120", 1),
    "encoding": Case(lambda t, i: [_ros1(t, i, put_bytes("encoding", b"32FC9"))],
                     "image encoding '32FC9' is not a depth encoding depthnav reads", 1),
    "bigendian_7": Case(lambda t, i: [_ros1(t, i, put_bytes("is_bigendian", b"\x07"))],
                        "is_bigendian is 7, neither 0 nor 1", 1),
    "bigendian_flipped": Case(lambda t, i: [_ros1(t, i, put_bytes("is_bigendian", b"\x01"))],
                              "returns are no depth a camera measures", 1),
    "bigendian_flipped_16uc1": Case(lambda t, i: [_ros1(t, i, put_bytes("is_bigendian", b"\x01", "16UC1"),
                                                        encoding="16UC1")],
                                    "returns lie beyond 20 m, farther than depth cameras see", 1),
    "payload_flipped": Case(lambda t, i: [_ros1(t, i, payload(flip_all))], "negative", 1),
    "payload_random": Case(lambda t, i: [_ros1(t, i, payload(random_bytes))], "returns are no depth", 1),
    "payload_denormal": Case(lambda t, i: [_ros1(t, i, payload(denormals))], "under 1 mm): its bytes are corrupt", 1),
    "payload_huge": Case(lambda t, i: [_ros1(t, i, payload(huge))], "over 1000 m", 1),
    "data_length_short": Case(lambda t, i: [_ros1(t, i, add_u32("data_length", -4))], "skipped message 1", 1),
    "data_length_long": Case(lambda t, i: [_ros1(t, i, add_u32("data_length", 4096))],
                             "does not deserialize as sensor_msgs/msg/Image", 1),
    "first_message": Case(lambda t, i: [_ros1(t, i, payload(flip_all), message=0)], "skipped message 0", 0),
    "compressed_png": Case(lambda t, i: [_compressed(t, i, "16UC1", _png_broken)],
                           "a compressedDepth message's PNG does not decode", 1),
    "compressed_quantisation": Case(lambda t, i: [_compressed(t, i, "32FC1", _quant_huge)], "over 1000 m", 1),
    # Frames of another size within a recording: skipped.
    "bag_frame_larger": Case(lambda t, i: [_mixed(t, i, np.repeat(np.repeat(i[1], 2, 0), 2, 1))],
                             "the image is 280x240 but the camera_info (/camera/depth/camera_info) says 140x120", 1),
    "bag_sizes_mixed": Case(lambda t, i: [_mixed(t, i, i[1][:, :130], info=False), "--intrinsics", MODEL_K],
                            "the image is 130x120 but the first frame is 140x120", 1),
    "bag_sized_intrinsics": Case(lambda t, i: [_mixed(t, i, i[0][:100], at=0, info=False), "--intrinsics",
                                               f"{MODEL_K},140,120"],
                                 "skipped message 0 (stamp 100.000 s) of /camera/depth/image_raw: the image is "
                                 "140x100 but --intrinsics gives 140x120", 0),
    "camera_info_message_corrupt": Case(lambda t, i: [_info_k_corrupt(t, i)],
                                        "passed over 1 /camera/depth/camera_info message(s) (the first, message 0: "
                                        "fx 1, fy 138.565 give its 140x120 frames a field of view of 178.4 x 46.8 "
                                        "deg", -1),
    # ROS 2 bags with a message whose fields are inconsistent, as written.
    "ros2_layout": Case(lambda t, i: [_ros2(t, i, {1: {"height": 119}})],
                        "an image's data (67200 bytes) is not the 66640 bytes of its 119 rows", 1),
    "ros2_negative": Case(lambda t, i: [_ros2(t, i, frames=[i[0], -i[1], i[2]])],
                          " negative, 0 over 1000 m, 0 under 1 mm): its bytes are corrupt", 1),
    # Whole recordings with nothing to rank: one line.
    "every_message_corrupt": Case(lambda t, i: [_all_corrupt(t, i, [payload(flip_all)] * 3)],
                                  "all 3 messages on /camera/depth/image_raw are unusable: 100% of its 16800 returns "
                                  "are no depth a camera measures (16800 negative"),
    "every_message_corrupt_differently": Case(
        lambda t, i: [_all_corrupt(t, i, [payload(flip_all), put_u32("height", 5), put_bytes("encoding", b"rgb8\0")])],
        "none of the 3 messages on /camera/depth/image_raw is a usable depth frame (3 different problems); the first, "
        "message 0 (stamp 100.000 s): 100% of its 16800 returns are no depth"),
    "only_message_corrupt": Case(lambda t, i: [_ros1(t, i[:1], put_u32("height", 5), message=0)],
                                 "the one message on /camera/depth/image_raw is unusable: an image's data"),
    "camera_info_of_another_size": Case(lambda t, i: [_ros1(t, i, info_size=(640, 480), k=(615, 615, 319.5, 239.5))],
                                        "all 3 messages on /camera/depth/image_raw are unusable: the image is 140x120 "
                                        "but the camera_info (/camera/depth/camera_info) says 640x480"),
    "camera_info_fx_1": Case(lambda t, i: [_ros1(t, i, k=(1.0, 1.0, CX, CY))],
                             "/camera/depth/camera_info holds no pinhole camera's calibration (message 0: fx 1, fy 1 "
                             "give its 140x120 frames a field of view of 178.4 x 178.1 deg"),
    "camera_info_corner": Case(lambda t, i: [_ros1(t, i, k=(1.0, 1.0, 0.0, 0.0))],
                               "put the right edge of its 140x120 frames 89.6 deg off the optical axis"),
    "camera_info_inf": Case(lambda t, i: [_ros1(t, i, k=(float("inf"), F, CX, CY))],
                            "/camera/depth/camera_info holds no usable camera matrix K"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_input_is_refused_in_one_line_or_its_frame_skipped(tmp_path, model, images, name):
    case = CASES[name]
    args = case.make(tmp_path, images)
    out = tmp_path / "frames.csv"
    recording = not args[0].endswith((".npy", ".png"))
    proc = cli("predict", *args, "--model", str(model), *(["--csv", str(out)] if recording else []))
    assert "Traceback" not in proc.stderr
    if case.skipped is None:
        assert_one_line_error(proc, case.pattern)
        assert not out.exists()
        return
    assert proc.returncode == 0, proc.stderr
    told = [line for line in proc.stderr.splitlines() if "skipped" in line or "passed over" in line]
    assert len(told) == 1 and told[0].startswith(f"warning: {args[0]}: "), proc.stderr
    assert case.pattern in told[0], told[0]
    rows = list(csv.DictReader(out.open()))
    if case.skipped < 0:  # a CameraInfo message passed over: every frame ranked
        assert len(rows) == 3 and "3 frames of" in proc.stdout
        return
    topic = COMPRESSED if name.startswith("compressed") else TOPIC
    assert f"skipped message {case.skipped} (" in told[0] and f"of {topic}: " in told[0]
    assert len(rows) == 2 and f"2 frames of {topic} (1 of its 3 messages skipped: see the warnings)" in proc.stdout
    kept = [100 + i for i in range(3) if i != case.skipped]
    assert [int(r["stamp_ns"]) // 1_000_000_000 for r in rows] == kept


def test_the_hostile_table_is_large():
    refused = sum(c.skipped is None for c in CASES.values())
    assert len(CASES) >= 25 and refused >= 10 and len(CASES) - refused >= 10


def test_a_skipped_frame_leaves_the_others_ranked_as_before(tmp_path, model, images):
    clean, damaged = tmp_path / "clean", tmp_path / "damaged"
    clean.mkdir()
    damaged.mkdir()
    _ros1(clean, images)
    _ros1(damaged, images, payload(random_bytes))
    rows = []
    for where in (clean, damaged):
        out = where / "f.csv"
        assert cli("predict", str(where / "rec.bag"), "--model", str(model), "--csv", str(out)).returncode == 0
        rows.append(list(csv.DictReader(out.open())))
    assert [r["stamp_ns"] for r in rows[1]] == [rows[0][0]["stamp_ns"], rows[0][2]["stamp_ns"]]
    for a, b in zip((rows[0][0], rows[0][2]), rows[1]):
        assert {k: v for k, v in a.items() if k != "frame"} == {k: v for k, v in b.items() if k != "frame"}


def test_many_skipped_messages_are_summed_up_after_ten_lines(tmp_path, model, images):
    frames = [images[i % 3] for i in range(14)]
    bag = tmp_path / "rec.bag"
    raws = write_bag(bag, frames)
    for raw in raws[1:13]:
        corrupt(bag, raw, put_u32("height", 7))
    proc = cli("predict", str(bag), "--model", str(model), "--csv", str(tmp_path / "f.csv"))
    assert proc.returncode == 0, proc.stderr
    told = [line for line in proc.stderr.splitlines() if "skipped" in line]
    assert len(told) == 11 and all(line.startswith(f"warning: {bag}: skipped message ") for line in told[:10])
    assert told[10].startswith(f"warning: {bag}: skipped 2 more messages of {TOPIC} (the last: message 12 (stamp "
                               "112.000 s): an image's data")
    assert "2 frames of /camera/depth/image_raw (12 of its 14 messages skipped" in proc.stdout


def test_a_mono16_topic_reads_as_millimetres(tmp_path, model, images):
    for encoding in ("16UC1", "mono16"):
        where = tmp_path / encoding
        where.mkdir()
        _ros1(where, images, encoding=encoding)
        proc = cli("predict", str(where / "rec.bag"), "--model", str(model), "--csv", str(where / "f.csv"))
        assert proc.returncode == 0, proc.stderr
    read = [list(csv.DictReader((tmp_path / e / "f.csv").open())) for e in ("16UC1", "mono16")]
    assert read[0] == read[1]


def test_intrinsics_of_another_size_are_warned_about_without_a_size(tmp_path, model):
    frame = _frame(tmp_path, (960, 1280))
    proc = cli("predict", frame, "--model", str(model), "--intrinsics", "615,615,319.5,239.5")
    assert proc.returncode == 0, proc.stderr
    told = [line for line in proc.stderr.splitlines() if "principal point" in line]
    assert told == [f"warning: {frame}: its camera's principal point (319.5, 239.5) lies 25% of the frame size from "
                    "the centre of its 1280x960 frames (639.5, 479.5); intrinsics of another image size? Give "
                    "--intrinsics fx,fy,cx,cy,width,height to have the frames' size checked"]
    proc = cli("predict", frame, "--model", str(model), "--intrinsics", "1230,1230,639.5,479.5,1280,960")
    assert proc.returncode == 0 and "principal point" not in proc.stderr, proc.stderr


@pytest.mark.parametrize(("values", "pattern"), [
    (np.full((4, 4), -2.0), "100% of its 16 returns are no depth a camera measures (16 negative"),
    (np.full((4, 4), 5e3), "(0 negative, 16 over 1000 m, 0 under 1 mm)"),
    (np.full((4, 4), 1e-40), "(0 negative, 0 over 1000 m, 16 under 1 mm)"),
    (np.full((4, 4), 30.0), "100% of its 16 returns lie beyond 20 m"),
])
def test_depths_no_camera_measures_are_corrupt(values, pattern):
    with pytest.raises(FrameError) as err:
        check_depths(values.astype(np.float32), "x.bag")
    assert pattern in str(err.value) and str(err.value).startswith("x.bag: ")
    fine = np.full((20, 20), 2.0)
    fine[0, :19] = [-1.0, 5e3, 1e-40, 30.0] * 4 + [-1.0] * 3  # 19 odd pixels in 400: the range cut's to drop
    check_depths(fine, "x.bag")
    check_depths(np.full((4, 4), np.nan), "x.bag")  # no return at all: an empty frame, not a corrupt one


def test_decode_image_checks_the_layout_before_reading_it():
    from types import SimpleNamespace

    good = SimpleNamespace(encoding="32FC1", height=2, width=2, step=8, is_bigendian=0,
                           data=np.full(4, 2.0, "<f4").view(np.uint8))
    assert np.array_equal(decode_image(good, "x"), np.full((2, 2), 2.0, np.float32))
    padded = SimpleNamespace(**{**vars(good), "step": 12, "data": np.zeros(24, np.uint8)})
    assert np.isnan(decode_image(padded, "x")).all()  # rows 12 bytes apart, 8 of them pixels
    for change, pattern in (({"data": np.zeros(12, np.uint8)}, "data (12 bytes) is not the 16 bytes"),
                            ({"encoding": "rgb8"}, "'rgb8' is not a depth encoding depthnav reads (16UC1, mono16, "
                                                   "32FC1)"),
                            ({"width": 0}, "an image of 0x2 pixels"), ({"is_bigendian": 2}, "is_bigendian is 2")):
        with pytest.raises(FrameError, match=None) as err:
            decode_image(SimpleNamespace(**{**vars(good), **change}), "x")
        assert pattern in err.value.problem
