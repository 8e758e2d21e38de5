"""`depthnav predict RECORDING`: ROS 1 and ROS 2 bags written with rosbags' own writers, read back
and ranked frame by frame, against the same images given as .npy files."""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_one_line_error, cli
from depthnav.deploy.predict import predict
from depthnav.deploy.predict import run as run_predict
from depthnav.deploy.bag import camera_from_info
from depthnav.deploy.frames import InputOptions, Intrinsics
from depthnav.deploy.modelfile import load_model
from depthnav.deploy.recording import RecordingOptions
from depthnav.errors import DepthnavError
from depthnav.ood import check_frame, reference_from_meta

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TOPIC, INFO = "/camera/depth/image_raw", "/camera/depth/camera_info"


def write_bag(path: Path, frames: np.ndarray, encoding: str = "32FC1", info: bool = True, ros: int = 1,
              fx: float = 138.565, cx: float = 69.5, cy: float = 59.5, storage: str = "mcap",
              bigendian: bool = False, distortion: tuple[float, ...] = (0.0,) * 5) -> Path:
    """A bag of ``frames`` (N, H, W) metres on TOPIC, with a CameraInfo on INFO when ``info``."""
    store = Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE
    ts = get_typestore(store)
    Image, Info = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    RegionOfInterest = ts.types["sensor_msgs/msg/RegionOfInterest"]
    order = ">" if bigendian else "<"
    n, h, w = frames.shape
    if encoding == "16UC1":
        raw = np.nan_to_num(np.round(frames * 1000), nan=0).astype(f"{order}u2")
    else:
        raw = frames.astype(f"{order}f4")
    serialize = ts.serialize_ros1 if ros == 1 else ts.serialize_cdr
    extra = {"seq": 0} if ros == 1 else {}
    k = np.array([fx, 0, cx, 0, fx, cy, 0, 0, 1], dtype=np.float64)
    mats = {("K" if ros == 1 else "k"): k, ("D" if ros == 1 else "d"): np.asarray(distortion, dtype=np.float64),
            ("R" if ros == 1 else "r"): np.eye(3).ravel(), ("P" if ros == 1 else "p"): np.zeros(12)}
    writer = Writer1(path) if ros == 1 else Writer2(path, version=9, storage_plugin=(
        StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3))
    with writer:
        image_conn = writer.add_connection(TOPIC, Image.__msgtype__, typestore=ts)
        info_conn = writer.add_connection(INFO, Info.__msgtype__, typestore=ts) if info else None
        for i in range(n):
            stamp = 1_000_000_000 * (100 + i) + 50_000_000 * i
            head = Header(stamp=Time(sec=100 + i, nanosec=50_000_000 * i), frame_id="camera", **extra)
            if info_conn is not None:
                msg = Info(header=head, height=h, width=w, distortion_model="plumb_bob", binning_x=0, binning_y=0,
                           roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **mats)
                writer.write(info_conn, stamp, serialize(msg, Info.__msgtype__))
            msg = Image(header=head, height=h, width=w, encoding=encoding, is_bigendian=int(bigendian),
                        step=w * raw.itemsize, data=raw[i].reshape(-1).view(np.uint8))
            writer.write(image_conn, stamp, serialize(msg, Image.__msgtype__))
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _expected(model: Path, tmp: Path, image: np.ndarray, goal: str | None = None):
    npy = tmp / "frame.npy"
    np.save(npy, image)
    from depthnav.goal import parse_goal

    return predict(model, str(npy), goal=parse_goal(goal) if goal else None)[0]


@pytest.mark.parametrize(("ros", "storage", "encoding", "info", "bigendian"), [
    (1, "", "32FC1", True, False), (1, "", "16UC1", False, False), (2, "mcap", "16UC1", True, True),
    (2, "sqlite3", "32FC1", False, False)])
def test_bag_frames_rank_as_the_same_images_given_as_npy(tmp_path, model, images, ros, storage, encoding, info,
                                                          bigendian):
    path = tmp_path / ("rec.bag" if ros == 1 else "rec")
    write_bag(path, images, encoding, info, ros, storage=storage or "mcap", bigendian=bigendian)
    spec = str(path) if ros == 1 else str(next(path.glob("*.mcap" if storage == "mcap" else "*.db3")))
    out = tmp_path / "frames.csv"
    opts = RecordingOptions(topic=TOPIC, csv=out)
    inputs = InputOptions(intrinsics=None if info else "138.565,138.565,69.5,59.5")
    report = run_predict(model, spec, 5, "6,1", 0.3, None, recording=opts, inputs=inputs)
    assert f"3 frames of {TOPIC}" in report and ("camera_info" if info else "--intrinsics") in report
    rows = _rows(out)
    assert [int(r["frame"]) for r in rows] == [0, 1, 2]
    assert float(rows[2]["time_s"]) == pytest.approx(2.1)  # stamps 100 s, 101.05 s, 102.1 s
    for row, image in zip(rows, images):
        seen = np.round(image * 1000) / 1000 if encoding == "16UC1" else image  # millimetres
        want = _expected(model, tmp_path, seen.astype(np.float32), "6,1")
        assert [float(row[f"angle{r + 1}"]) for r in range(5)] == pytest.approx(want.angles[want.top], abs=1e-6)
        assert [float(row[f"confidence{r + 1}"]) for r in range(5)] == pytest.approx(want.confidence[want.top],
                                                                                    abs=2e-6)
        assert [float(a) for a in row["to_goal_angles"].split()] == pytest.approx(want.angles[want.to_goal], abs=1e-6)


def test_a_larger_recording_is_resampled_to_the_models_intrinsics(tmp_path, model, images):
    big = np.repeat(np.repeat(images, 2, axis=1), 2, axis=2)  # 280x240, twice the focal length
    path = write_bag(tmp_path / "big.bag", big, fx=2 * 138.565, cx=139.5, cy=119.5)
    out, sheet, gif = tmp_path / "f.csv", tmp_path / "sheet.png", tmp_path / "frames.gif"
    proc = cli("predict", str(path), "--model", str(model), "--csv", str(out), "--png", str(sheet),
               "--video", str(gif))
    assert proc.returncode == 0, proc.stderr
    want = _expected(model, tmp_path, images[1])
    row = _rows(out)[1]
    assert [float(row[f"confidence{r + 1}"]) for r in range(5)] == pytest.approx(want.confidence[want.top], abs=2e-6)
    import imageio.v2 as imageio

    assert sheet.is_file() and len(imageio.mimread(gif)) == 3


def test_bad_recordings_are_one_line_errors(tmp_path, model, images):
    bag = write_bag(tmp_path / "ok.bag", images[:1], info=False)
    csv_out = tmp_path / "x.csv"

    def refuse(spec, pattern, intrinsics=None, depth_scale=None, **opts):
        with pytest.raises(DepthnavError, match=pattern):
            run_predict(model, str(spec), 5, None, 0.3, None, recording=RecordingOptions(csv=csv_out, **opts),
                        inputs=InputOptions(intrinsics, depth_scale))
        assert not csv_out.exists()

    refuse(bag, rf"has no image topic /depth; its depth image topics: {TOPIC}", topic="/depth")
    refuse(bag, "has no camera_info for .* give the recording's intrinsics with --intrinsics")
    refuse(bag, r"falls short of the model's \(53.6 x 46.8 deg\) horizontally", intrinsics="300,300,69.5,59.5")
    refuse(bag, "must be four numbers", intrinsics="138,138,69")
    refuse(bag, "--depth-scale is for a single .png or .npy frame", intrinsics="138.565,138.565,69.5,59.5",
           depth_scale="tum")
    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Header, Time = (ts.types[t] for t in ("sensor_msgs/msg/Image", "std_msgs/msg/Header",
                                                 "builtin_interfaces/msg/Time"))
    with Writer1(tmp_path / "rgb.bag") as writer:
        conn = writer.add_connection(TOPIC, Image.__msgtype__, typestore=ts)
        msg = Image(header=Header(seq=0, stamp=Time(sec=1, nanosec=0), frame_id="c"), height=2, width=2,
                    encoding="rgb8", is_bigendian=0, step=6, data=np.zeros(12, np.uint8))
        writer.write(conn, 1, ts.serialize_ros1(msg, Image.__msgtype__))
    refuse(tmp_path / "rgb.bag", "image encoding 'rgb8' is not a depth encoding depthnav reads", intrinsics="1,1,0,0",
           topic=TOPIC)
    refuse(tmp_path / "rgb.bag", rf"holds no depth image topic \(Image 16UC1 or 32FC1, or compressedDepth\) "
                                 rf"\(left out, not depth: {TOPIC}\)", intrinsics="1,1,0,0")
    for ros in (1, 2):  # a topic declared with no message: said so, not blamed on its camera_info
        empty = write_bag(tmp_path / f"empty{ros}{'.bag' if ros == 1 else ''}", images[:0], info=False, ros=ros)
        refuse(empty, rf"holds no messages on {TOPIC} \(the topic is declared but empty\)", topic=TOPIC)
    broken = tmp_path / "broken.bag"
    broken.write_bytes(bag.read_bytes()[:200])
    proc = cli("predict", str(broken), "--model", str(model), "--csv", str(csv_out))
    assert_one_line_error(proc, "is not a readable ROS bag")
    with pytest.raises(DepthnavError, match="say where its per-frame predictions go with --csv"):
        run_predict(model, str(bag), 5, None, 0.3, None)
    np.save(tmp_path / "one.npy", images[0])
    with pytest.raises(DepthnavError, match="--topic, --csv and --video are for a recording"):
        run_predict(model, str(tmp_path / "one.npy"), 5, None, 0.3, None, recording=RecordingOptions(topic=TOPIC))


def test_a_recording_of_almost_empty_frames_is_warned_about(tmp_path, model, images):
    frames = images[:3].copy()
    frames[1:] = np.nan  # two frames with no return at all (a wrong topic, or units)
    bag = write_bag(tmp_path / "empty.bag", frames, encoding="16UC1")
    proc = cli("predict", str(bag), "--model", str(model), "--csv", str(tmp_path / "e.csv"))
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if "almost empty" in line]
    assert lines == [f"warning: 2 of 3 frames have under 1% of their pixels in the sensor's range (0.4-5.0 m; first: "
                     f"frame 1): the model sees almost empty images there; check {TOPIC}'s encoding and units"]


def test_an_interrupted_recording_leaves_no_partial_output(tmp_path, model, images, monkeypatch):
    from depthnav.deploy import recording

    bag = write_bag(tmp_path / "r.bag", images[:3])
    out = tmp_path / "f.csv"
    real, rows = recording._row, []

    def row(*args):
        rows.append(1)
        if len(rows) == 2:
            raise KeyboardInterrupt
        return real(*args)
    monkeypatch.setattr(recording, "_row", row)
    with pytest.raises(KeyboardInterrupt):
        run_predict(model, str(bag), 5, None, 0.3, None, recording=RecordingOptions(csv=out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.bag"]
    monkeypatch.setattr(recording, "_row", real)
    import imageio.v2 as imageio

    def mimsave(path, *args, **kwargs):
        Path(path).write_bytes(b"GIF89a")  # a first part of the file, then Ctrl-C
        raise KeyboardInterrupt
    monkeypatch.setattr(imageio, "mimsave", mimsave)
    with pytest.raises(KeyboardInterrupt):
        run_predict(model, str(bag), 5, None, 0.3, None, recording=RecordingOptions(video=tmp_path / "v.gif"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.bag"]


def test_a_video_that_cannot_be_written_is_one_line(tmp_path, model, images):
    bag = write_bag(tmp_path / "r.bag", images[:2])
    (tmp_path / "v.gif.partial.gif").mkdir()  # where the video is made: not a file that can be opened
    proc = cli("predict", str(bag), "--model", str(model), "--video", str(tmp_path / "v.gif"))
    assert proc.returncode == 2 and "Exception ignored" not in proc.stderr and "Traceback" not in proc.stderr
    assert [line for line in proc.stderr.splitlines() if line.startswith("error: ")] == [
        f"error: cannot write {tmp_path / 'v.gif'} (Is a directory); choose a writable --video path"]
    assert not (tmp_path / "v.gif").exists()


def test_a_missing_rosbags_names_the_extra(tmp_path, model, images, monkeypatch):
    bag = write_bag(tmp_path / "r.bag", images[:1])
    for name in ("rosbags", "rosbags.highlevel"):  # as if it were not installed
        monkeypatch.setitem(sys.modules, name, None)
    proc = cli("predict", str(bag), "--model", str(model), "--csv", str(tmp_path / "o.csv"))
    assert_one_line_error(proc, "reading ROS bags needs the rosbags package: pip install 'depthnav[ros]'")


def test_the_csv_holds_every_angle_the_free_count_and_the_ood_verdict(tmp_path, compact_runs, tiny_dataset,
                                                                       tiny_val, images):
    from model_files import with_ood, without_ood

    base = compact_runs.model("collision_free")
    ood_model = with_ood(base, tmp_path / "ood.pt", tiny_dataset, tiny_val)
    frames = np.concatenate([images[:2], np.full((1, 120, 140), 0.45, np.float32)])  # the last: a wall, unlike training
    bag = write_bag(tmp_path / "r.bag", frames)
    out = tmp_path / "f.csv"
    proc = cli("predict", str(bag), "--model", str(ood_model), "--csv", str(out))
    assert proc.returncode == 0, proc.stderr
    warned = proc.stderr.strip().splitlines()
    assert len(warned) == 1 and warned[0].startswith("warning: 1 of 3 frames are unlike the model's training images "
                                                     "(worst: frame 2, rows ")
    assert re.search(r"^3 frames in [0-9.]+ s, [0-9.]+ ms per frame \(read, decode, resample, check and predict; "
                     r"model only: [0-9.]+ ms\)$", proc.stdout, re.M), proc.stdout
    rows = _rows(out)
    angles = load_model(ood_model).angles
    names = [f"conf_{a:+.3f}" for a in angles]
    assert list(rows[0])[-len(names) - 3:] == ["n_free", "ood", "ood_excess"] + names
    for i, row in enumerate(rows):
        npy = tmp_path / f"{i}.npy"
        np.save(npy, frames[i])
        want = predict(ood_model, str(npy))[0].confidence
        assert [float(row[n]) for n in names] == pytest.approx(want, abs=2e-6)
        assert int(row["n_free"]) == int(np.sum(want >= 0.5))
    assert [row["ood"] for row in rows] == ["0", "0", "1"]
    ref = reference_from_meta(load_model(ood_model).meta["ood"])
    excess = [float(row["ood_excess"]) for row in rows]
    assert excess == pytest.approx([check_frame(ref, f).excess for f in frames], abs=6e-4)  # 3 decimals
    assert excess[2] > max(excess[:2])
    plain = without_ood(base, tmp_path / "plain.pt")
    out2 = tmp_path / "g.csv"
    proc = cli("predict", str(bag), "--model", str(plain), "--csv", str(out2))
    assert proc.returncode == 0 and proc.stderr.count("warning: ") == 1
    assert "carries no training statistics" in proc.stderr
    assert {row["ood"] for row in _rows(out2)} == {""} and {row["ood_excess"] for row in _rows(out2)} == {""}



def test_a_camera_infos_distortion_is_undone(tmp_path, model):
    from test_frames import PLUMB_BOB, _ideal, _scene

    from depthnav.config import CameraConfig
    from depthnav.deploy.frames import frame_map

    lens = Intrinsics(560.0, 560.0, 322.3, 236.8, 640, 480, "plumb_bob", PLUMB_BOB)
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    frame = _scene(*_ideal((u - lens.cx) / lens.fx, (v - lens.cy) / lens.fy, PLUMB_BOB))[None]
    bag = write_bag(tmp_path / "lens.bag", frame, fx=560.0, cx=322.3, cy=236.8, distortion=PLUMB_BOB)
    out = tmp_path / "f.csv"
    report = run_predict(model, str(bag), 5, None, 0.3, None, recording=RecordingOptions(csv=out))
    assert "undistorted the frames' plumb_bob lens distortion (D -0.12, 0.035, 0.0012, -0.0008, -0.004)" in report
    npy = tmp_path / "undistorted.npy"
    np.save(npy, frame_map(lens, CameraConfig(), "x").apply(frame[0], "x"))
    want = predict(model, str(npy))[0]
    row = _rows(out)[0]
    assert [float(row[f"confidence{r + 1}"]) for r in range(5)] == pytest.approx(want.confidence[want.top], abs=2e-6)


def test_camera_info_gives_k_and_d_or_for_a_rectified_topic_p():
    from types import SimpleNamespace

    info = SimpleNamespace(width=640, height=480, distortion_model="plumb_bob", d=[0.1, 0.0, 0.0, 0.0, 0.0],
                           k=[600.0, 0, 320.0, 0, 601.0, 240.0, 0, 0, 1], p=[590.0, 0, 318.0, 0, 0, 591.0, 238.0, 0,
                                                                            0, 0, 1, 0])
    assert camera_from_info(info) == Intrinsics(600.0, 601.0, 320.0, 240.0, 640, 480, "plumb_bob",
                                                (0.1, 0.0, 0.0, 0.0, 0.0))
    assert camera_from_info(info, rectified=True) == Intrinsics(590.0, 591.0, 318.0, 238.0, 640, 480)
