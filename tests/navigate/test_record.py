"""`depthnav navigate --record DIR`: episodes written as ROS 2 bags (MCAP), checked against other
libraries: every message encoder against rosbags' serializer, the files with the ``mcap`` reader
and rosbags' AnyReader, the camera's frames with SciPy's rotations, and the learned planner's
logged confidences against `depthnav predict` run on the recorded images."""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_one_line_error, cli
from depthnav.navigate import record_cdr as cdr
from depthnav.navigate import results
from depthnav.navigate.record import CONFIDENCE, IMAGE, STYLES, TOPICS, candidate_markers
from depthnav.navigate.local.base import Checked

rosbags = pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
RUN = ["--planners", "exhaustive,learned_to_goal", "--barrels", "3", "--scenes", "1",
       "--set", "planner.exhaustive.angles=40"]
"""Four episodes: exhaustive and learned to-goal, each with PiPS and with the cost map."""
STAMPED = (IMAGE, "/camera/depth/camera_info", "/odom", "/plan", "/global_path", "/costmap")
"""The topics whose messages carry a header."""


def _header(ns: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                    frame_id=frame)


def _pose(x: float, y: float, z: float, q: tuple[float, ...]):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))


def _marker(ns, ident, kind, space, pose, scale, colour, points, action=0):
    empty = np.zeros(0, np.uint8)
    return T["visualization_msgs/msg/Marker"](
        header=_header(ns, "map"), ns=space, id=ident, type=kind, action=action, pose=pose,
        scale=T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
        color=T["std_msgs/msg/ColorRGBA"](r=colour[0], g=colour[1], b=colour[2], a=colour[3]),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
        points=[T["geometry_msgs/msg/Point"](x=float(a), y=float(b), z=float(c)) for a, b, c in points], colors=[],
        texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](header=_header(0, ""), format="", data=empty),
        uv_coordinates=[], text="", mesh_resource="", mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=empty),
        mesh_use_embedded_materials=False)


def _ref(msg) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))


def test_every_encoder_writes_rosbags_bytes():
    ns, rng = 12_345_678_901, np.random.default_rng(0)
    depth = rng.uniform(0.5, 5, (3, 4)).astype(np.float32)
    depth[0, 1] = np.nan
    image = T["sensor_msgs/msg/Image"](header=_header(ns, "cam"), height=3, width=4, encoding="32FC1", is_bigendian=0,
                                       step=16, data=depth.reshape(-1).view(np.uint8))
    assert cdr.image_32fc1(ns, "cam", depth) == _ref(image)
    info = T["sensor_msgs/msg/CameraInfo"](
        header=_header(ns, "cam"), height=120, width=140, distortion_model="plumb_bob", d=np.zeros(5),
        k=np.array([138.5, 0, 69.5, 0, 138.5, 59.5, 0, 0, 1.0]), r=np.eye(3).ravel(),
        p=np.array([138.5, 0, 69.5, 0, 0, 138.5, 59.5, 0, 0, 0, 1.0, 0]), binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    layout = cdr.camera_info("cam", 140, 120, 138.5, 138.5, 69.5, 59.5)
    assert layout.fill(cdr.stamp_bytes(ns)) == _ref(info)
    pose = np.array([1.5, -2.0, 0.7])
    q = (0.0, 0.0, math.sin(0.35), math.cos(0.35))
    twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.4, y=0.0, z=0.0),
                                         angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-0.2))
    odom = T["nav_msgs/msg/Odometry"](
        header=_header(ns, "map"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(1.5, -2.0, 0.0, q), covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
    stamp, where = cdr.stamp_bytes(ns), cdr.pose_bytes(pose)
    assert cdr.odometry("map", "base_link").fill(stamp, where, cdr.twist_bytes(0.4, -0.2)) == _ref(odom)
    Tf, V3 = T["geometry_msgs/msg/TransformStamped"], T["geometry_msgs/msg/Vector3"]
    tfs = [Tf(header=_header(ns, a), child_frame_id=b, transform=T["geometry_msgs/msg/Transform"](
        translation=V3(x=t[0], y=t[1], z=t[2]), rotation=T["geometry_msgs/msg/Quaternion"](x=t[3], y=t[4], z=t[5], w=t[6])))
        for a, b, t in (("map", "base_link", (1.5, -2.0, 0.0, *q)), ("base_link", "cam_l", (-0.087, 0, 0.297, 0, 0, 0, 1.0)))]
    tf = cdr.tf_message([("map", "base_link", None), ("base_link", "cam_l", (-0.087, 0, 0.297, 0, 0, 0, 1.0))])
    assert tf.fill(stamp, where, stamp) == _ref(T["tf2_msgs/msg/TFMessage"](transforms=tfs))
    for k in (0, 1, 4):
        poses = rng.uniform(-3, 3, (k, 3))
        stamped = [T["geometry_msgs/msg/PoseStamped"](header=_header(ns, "map"), pose=_pose(
            x, y, 0.0, (0.0, 0.0, math.sin(h / 2), math.cos(h / 2)))) for x, y, h in poses]
        assert cdr.path(ns, "map", poses) == _ref(T["nav_msgs/msg/Path"](header=_header(ns, "map"), poses=stamped))
    cells = rng.integers(-1, 101, (5, 3)).astype(np.int8)
    grid = T["nav_msgs/msg/OccupancyGrid"](header=_header(ns, "map"), info=T["nav_msgs/msg/MapMetaData"](
        map_load_time=_header(ns, "").stamp, resolution=0.05, width=5, height=3,
        origin=_pose(-1.0, -3.0, 0.0, (0, 0, 0, 1.0))), data=cells.T.reshape(-1))
    assert cdr.occupancy_grid(ns, "map", cells, (-1.0, -3.0), 0.05) == _ref(grid)
    values = rng.random(51).astype(np.float32)
    array = T["std_msgs/msg/Float32MultiArray"](layout=T["std_msgs/msg/MultiArrayLayout"](
        dim=[T["std_msgs/msg/MultiArrayDimension"](label="angle", size=51, stride=51)], data_offset=0), data=values)
    assert cdr.float32_array("angle", values) == _ref(array)


def test_the_kept_message_definitions_are_rosbags_own():
    """The golden copy in record_types (regenerate: see its docstring) covers every topic's type."""
    from depthnav.navigate.record_types import DEFINITIONS

    assert set(DEFINITIONS) == set(TOPICS.values())
    for name, (text, digest) in DEFINITIONS.items():
        assert (text, digest) == (STORE.generate_msgdef(name, ros_version=2)[0], STORE.hash_rihs01(name)), name


def test_markers_and_line_strip_runs_write_rosbags_bytes():
    """Every start alignment and style run of the array-built strips, against rosbags."""
    rng = np.random.default_rng(1)
    for trial in range(12):
        ns, prefix = int(rng.integers(0, 10**11)), "x" * trial
        n, k = int(rng.integers(1, 9)), int(rng.integers(1, 5))
        styles, points = np.sort(rng.integers(0, 3, n)), rng.random((n, k, 3))
        ours = cdr.Cdr()
        ours.u32(n + 2)
        cdr.marker(ours, ns, "map", prefix, 0, cdr.CUBE, cdr.DELETEALL)
        box = (1.0, 2.0, 0.5, *cdr.yaw_quaternion(0.3))
        cdr.marker(ours, ns, "map", "objects", 1, cdr.CYLINDER, pose=box, scale=(0.4, 0.4, 0.7), colour=(1, 0, 0, 1))
        cdr.LineStrips("map", STYLES).add(ours, ns, 2, styles, points)
        markers = [_marker(ns, 0, cdr.CUBE, prefix, _pose(0, 0, 0, (0, 0, 0, 1.0)), (1, 1, 1), (1, 1, 1, 1), [], 3),
                   _marker(ns, 1, cdr.CYLINDER, "objects", _pose(1.0, 2.0, 0.5, box[3:]), (0.4, 0.4, 0.7), (1, 0, 0, 1), [])]
        for i in range(n):
            space, colour, width = STYLES[styles[i]]
            markers.append(_marker(ns, 2 + i, cdr.LINE_STRIP, space, _pose(0, 0, 0, (0, 0, 0, 1.0)), (width, 0, 0),
                                   colour, points[i]))
        assert ours.bytes() == _ref(T["visualization_msgs/msg/MarkerArray"](markers=markers)), trial


def test_candidates_are_coloured_by_their_checks():
    poses = np.zeros((3, 11, 3))
    poses[..., 0] = np.linspace(0, 1, 11)
    checks = [Checked(poses, np.array([11, 4, 11]), np.array([False, False, False]), chosen=2)]
    msg = STORE.deserialize_cdr(candidate_markers(5, checks), "visualization_msgs/msg/MarkerArray")
    assert msg.markers[0].action == cdr.DELETEALL
    by_id = {m.id: m for m in msg.markers[1:]}
    assert sorted(m.ns for m in by_id.values()) == ["blocked", "chosen", "free"]
    blocked = next(m for m in by_id.values() if m.ns == "blocked")
    assert max(p.x for p in blocked.points) == pytest.approx(0.3)  # drawn up to its first colliding pose (4)
    assert max(p.x for p in next(m for m in by_id.values() if m.ns == "free").points) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, compact_runs):
    """One run with --record and the same run without, of the session's collision-free model."""
    root = tmp_path_factory.mktemp("record")
    model = str(compact_runs.model("collision_free"))
    done = cli("navigate", "--model", model, *RUN, "--out", str(root / "nav"), "--record", str(root / "bags"))
    assert done.returncode == 0, done.stderr
    plain = cli("navigate", "--model", model, *RUN, "--out", str(root / "plain"))
    assert plain.returncode == 0, plain.stderr
    return root, model


def _rows(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _messages(bag: Path) -> dict[str, list]:
    """topic -> [(log time ns, schema name, schema encoding, data)] read with the mcap library."""
    out: dict[str, list] = defaultdict(list)
    with open(bag / f"{bag.name}.mcap", "rb") as fh:
        for schema, channel, message in mcap_reader.make_reader(fh).iter_messages(log_time_order=True):
            assert channel.message_encoding == "cdr"
            out[channel.topic].append((message.log_time, schema.name, schema.encoding, message.data))
    return out


def test_recording_does_not_change_the_episodes(recorded):
    root, _ = recorded
    timing = set(results.TIMING_FIELDS)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in timing} for r in rows]  # noqa: E731
    assert strip(_rows(root / "nav" / "episodes.csv")) == strip(_rows(root / "plain" / "episodes.csv"))
    assert sorted(p.name for p in (root / "bags").iterdir()) == [f"episode_{i}" for i in range(4)]


def test_topics_counts_and_stamps(recorded):
    root, _ = recorded
    for row in _rows(root / "nav" / "episodes.csv"):
        bag = root / "bags" / f"episode_{row['episode']}"
        got = _messages(bag)
        replans, costmap = int(row["replannings"]), row["knowledge"] == "costmap"
        expected = set(TOPICS) - ({"/costmap"} if not costmap else set()) - \
            ({CONFIDENCE} if row["planner"] != "learned_to_goal" else set())
        assert set(got) == expected, row
        assert {name for msgs in got.values() for _, name, _, _ in msgs} <= set(TOPICS.values())
        assert all(enc == "ros2msg" for msgs in got.values() for _, _, enc, _ in msgs)
        assert len(got["/world"]) == 1 and len(got["/candidates"]) == len(got["/plan"]) == replans
        assert len(got[IMAGE]) == len(got["/camera/depth/camera_info"]) >= replans
        assert len(got["/odom"]) == len(got["/tf"]) > 10
        if row["planner"] == "learned_to_goal":
            assert len(got[CONFIDENCE]) == replans
        if costmap:
            assert 1 <= len(got["/costmap"]) <= replans
        for topic, msgs in got.items():
            stamps = [t for t, _, _, _ in msgs]
            assert stamps == sorted(stamps), topic
            if topic in STAMPED:
                head = [STORE.deserialize_cdr(d, TOPICS[topic]).header.stamp for _, _, _, d in msgs]
                assert [s.sec * 10**9 + s.nanosec for s in head] == stamps, topic
        assert got["/odom"][-1][0] / 1e9 == pytest.approx(float(row["time_s"]), abs=0.006)


def test_both_readers_read_every_message_as_written(recorded):
    root, _ = recorded
    bag = root / "bags" / "episode_1"
    counted = sum(len(v) for v in _messages(bag).values())
    for path in (bag, bag / "episode_1.mcap"):
        with AnyReader([path], default_typestore=STORE) as reader:
            seen = 0
            for conn, _, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                assert bytes(STORE.serialize_cdr(msg, conn.msgtype)) == bytes(raw), conn.topic
                seen += 1
        assert seen == counted


def test_tf_chain_puts_the_camera_at_its_mount_looking_ahead(recorded):
    from scipy.spatial.transform import Rotation

    root, _ = recorded
    got = _messages(root / "bags" / "episode_0")
    odom = {t: STORE.deserialize_cdr(d, "nav_msgs/msg/Odometry") for t, _, _, d in got["/odom"]}
    for t, _, _, data in got["/tf"][::7]:
        frames = {(x.header.frame_id, x.child_frame_id): x.transform for x in
                  STORE.deserialize_cdr(data, "tf2_msgs/msg/TFMessage").transforms}
        assert set(frames) == {("map", "base_link"), ("base_link", "camera_link"),
                               ("camera_link", "camera_depth_optical_frame")}
        world = np.eye(4)
        for key in (("map", "base_link"), ("base_link", "camera_link"), ("camera_link", "camera_depth_optical_frame")):
            tr = frames[key]
            step = np.eye(4)
            step[:3, :3] = Rotation.from_quat([tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]).as_matrix()
            step[:3, 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
            world = world @ step
        p, o = odom[t].pose.pose.position, odom[t].pose.pose.orientation
        heading = 2 * math.atan2(o.z, o.w)
        assert (p.x, p.y) == (frames[("map", "base_link")].translation.x, frames[("map", "base_link")].translation.y)
        ahead = np.array([math.cos(heading), math.sin(heading), 0.0])
        np.testing.assert_allclose(world[:3, 2], ahead, atol=1e-9)  # the optical axis looks where the robot heads
        np.testing.assert_allclose(world[:3, 1], [0, 0, -1], atol=1e-9)  # image rows run down
        np.testing.assert_allclose(world[:3, 3], [p.x - 0.087 * ahead[0], p.y - 0.087 * ahead[1], 0.297], atol=1e-9)


def test_predict_on_the_recording_gives_the_confidences_the_planner_logged(recorded, tmp_path):
    root, model = recorded
    row = next(r for r in _rows(root / "nav" / "episodes.csv") if r["planner"] == "learned_to_goal")
    bag = root / "bags" / f"episode_{row['episode']}"
    out = tmp_path / "frames.csv"
    done = cli("predict", str(bag / f"{bag.name}.mcap"), "--topic", IMAGE, "--model", model, "--csv", str(out))
    assert done.returncode == 0, done.stderr
    frames = {int(r["stamp_ns"]): r for r in _rows(out)}  # equal stamps: the same pose, the same image
    logged = [(t, np.frombuffer(STORE.deserialize_cdr(d, TOPICS[CONFIDENCE]).data, np.float32))
              for t, _, _, d in _messages(bag)[CONFIDENCE]]
    assert len(logged) == int(row["replannings"])
    for stamp, confidence in logged:
        frame = frames[stamp]
        predicted = np.array([float(v) for k, v in frame.items() if k.startswith("conf_")], np.float32)
        np.testing.assert_allclose(predicted, confidence, atol=2e-6)


def test_only_the_chosen_episode_overwrite_and_bad_record_input(recorded, tmp_path):
    root, model = recorded
    base = ["navigate", "--model", model, *RUN]
    one = cli(*base, "--out", str(tmp_path / "one"), "--record", str(tmp_path / "bags"), "--episode", "2")
    assert one.returncode == 0, one.stderr
    assert [p.name for p in (tmp_path / "bags").iterdir()] == ["episode_2"]
    assert (tmp_path / "one" / "episode_2.png").is_file()
    again = cli(*base, "--out", str(tmp_path / "one"), "--record", str(tmp_path / "bags"), "--episode", "3",
                "--overwrite")
    assert again.returncode == 0, again.stderr
    assert [p.name for p in (tmp_path / "bags").iterdir()] == ["episode_3"]
    assert_one_line_error(cli(*base, "--out", str(tmp_path / "two"), "--record", str(tmp_path / "bags")),
                          "already holds files")
    assert_one_line_error(cli(*base, "--out", str(tmp_path / "three"), "--record", str(tmp_path / "three" / "b")),
                          "must lie outside --out")
    (tmp_path / "file").write_text("x")
    assert_one_line_error(cli(*base, "--out", str(tmp_path / "four"), "--record", str(tmp_path / "file")), "is a file")
    assert_one_line_error(cli(*base, "--out", str(tmp_path / "five"), "--record", str(tmp_path / "no" / "such")),
                          "--record")
    assert not (tmp_path / "two").exists() and not (tmp_path / "four").exists()


def test_the_picture_is_drawn_from_the_bag_alone(recorded, tmp_path):
    from depthnav.navigate.record_draw import main

    root, _ = recorded
    png = tmp_path / "episode.png"
    assert main([str(root / "bags" / "episode_1" / "episode_1.mcap"), "--png", str(png), "--fans", "3"]) == 0
    assert png.stat().st_size > 20_000
    assert main([str(tmp_path), "--png", str(tmp_path / "x.png")]) == 2


def test_resume_records_the_rest_and_refuses_a_finished_episode_without_its_bag(recorded, tmp_path):
    root, model = recorded
    base = ["navigate", "--model", model, *RUN, "--set", "record_states=false", "--out", str(tmp_path / "nav"),
            "--record", str(tmp_path / "bags")]
    assert cli(*base).returncode == 0
    first = (tmp_path / "bags" / "episode_3" / "episode_3.mcap").read_bytes()
    table = tmp_path / "nav" / "episodes.csv"  # made into a run killed after its first two episodes
    lines = table.read_text().splitlines(keepends=True)
    (tmp_path / "nav" / "episodes.csv.partial").write_text("".join(lines[:3]))
    table.unlink()
    for episode in (2, 3):
        (tmp_path / "bags" / f"episode_{episode}" / f"episode_{episode}.mcap").unlink()
        (tmp_path / "bags" / f"episode_{episode}" / "metadata.yaml").unlink()
        (tmp_path / "bags" / f"episode_{episode}").rmdir()
    done = cli(*base, "--resume")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "bags" / "episode_3" / "episode_3.mcap").read_bytes() == first  # the same episode, the same bag
    (tmp_path / "nav" / "episodes.csv.partial").write_text("".join(lines[:3]))
    table.unlink()
    assert_one_line_error(cli(*base[:-1], str(tmp_path / "other"), "--resume"), "lacks the bag of finished episode 0")
