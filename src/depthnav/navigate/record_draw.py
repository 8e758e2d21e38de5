"""A picture of one recorded episode drawn from its bag alone (``depthnav navigate --record``):
top-down, the world's markers (``/world``), the global path (``/global_path``, the last one
dashed), the path driven (``/odom``), a few replannings' candidate fans (``/candidates``:
blue free, red blocked, green chosen) with the robot where each was planned, and beside it the
depth image (``/camera/depth/image_raw``) of the middle one of them.

    python -m depthnav.navigate.record_draw RUN/episode_3 --png episode_3.png [--fans 4]

The bag may be given as its directory or its ``.mcap`` file; it is read with rosbags.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthnav.errors import DepthnavError
from depthnav.figures import pyplot, save_figure
from depthnav.navigate.record import IMAGE


@dataclass
class Episode:
    """What the picture needs of a bag."""

    world: list[Any] = field(default_factory=list)
    """The /world markers."""
    routes: list[np.ndarray] = field(default_factory=list)
    """(K, 2) each /global_path, in order."""
    driven: list[tuple[float, float]] = field(default_factory=list)
    """(x, y) of every /odom message."""
    fans: list[tuple[int, Any]] = field(default_factory=list)
    """(stamp ns, MarkerArray) of the drawn replannings."""
    image: tuple[int, np.ndarray] | None = None
    """(stamp ns, (H, W) metres) of the frame drawn beside."""
    about: dict[str, Any] = field(default_factory=dict)
    """The bag's ``custom_data`` (the episode's planner, outcome...)."""


def _bag_path(spec: Path) -> Path:
    """The bag directory of ``spec`` (a .mcap file is read through its directory, as predict reads it)."""
    if spec.is_file() and (spec.parent / "metadata.yaml").is_file():
        return spec.parent
    if spec.is_dir() and (spec / "metadata.yaml").is_file():
        return spec
    raise DepthnavError(f"{spec} is not a recorded episode: give RUN/episode_N (a bag directory) or its .mcap file")


def read_episode(spec: Path, fans: int = 4) -> Episode:
    """The parts of the bag at ``spec`` the picture draws; ``fans`` replannings' candidates,
    evenly spread over the episode."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise DepthnavError("reading a recording needs rosbags: pip install 'depthnav[ros]'") from None
    bag, out = _bag_path(spec), Episode()
    with AnyReader([bag]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        if "/candidates" not in by_topic or "/world" not in by_topic:
            raise DepthnavError(f"{spec} holds no /world or /candidates: record it with `depthnav navigate --record`")
        stamps = [ts for _, ts, _ in reader.messages(connections=[by_topic["/candidates"]])]
        chosen = set(np.unique(np.linspace(0, len(stamps) - 1, min(fans, len(stamps))).astype(int)).tolist())
        wanted = {stamps[i] for i in chosen}
        middle = stamps[sorted(chosen)[len(chosen) // 2]]
        for conn, ts, raw in reader.messages():
            _take(out, reader, conn, ts, raw, wanted, middle)
    out.about = _custom_data(bag)
    return out


def _take(out: Episode, reader: Any, conn: Any, ts: int, raw: bytes, wanted: set[int], middle: int) -> None:
    """Keep what one message adds to the picture (deserialising only what is drawn)."""
    topic = conn.topic
    if topic == "/odom":
        msg = reader.deserialize(raw, conn.msgtype)
        out.driven.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
    elif topic == "/world":
        out.world = reader.deserialize(raw, conn.msgtype).markers
    elif topic == "/global_path":
        poses = reader.deserialize(raw, conn.msgtype).poses
        out.routes.append(np.array([(p.pose.position.x, p.pose.position.y) for p in poses]).reshape(-1, 2))
    elif topic == "/candidates" and ts in wanted and all(s != ts for s, _ in out.fans):
        out.fans.append((ts, reader.deserialize(raw, conn.msgtype)))
    elif topic == IMAGE and ts <= middle:
        msg = reader.deserialize(raw, conn.msgtype)
        out.image = (ts, np.frombuffer(msg.data, "<f4").reshape(msg.height, msg.width))


def _custom_data(bag: Path) -> dict[str, Any]:
    """The bag's ``custom_data.depthnav`` (JSON), {} when absent."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text()).get("rosbag2_bagfile_information", {})
    text = (meta.get("custom_data") or {}).get("depthnav")
    return json.loads(text) if text else {}


def _draw_marker(ax: Any, marker: Any) -> None:
    """One /world marker top-down: a CYLINDER as a disc, a CUBE as its turned rectangle."""
    from matplotlib.patches import Circle, Polygon

    c = marker.color
    colour = (c.r, c.g, c.b, c.a)
    x, y = marker.pose.position.x, marker.pose.position.y
    if marker.type == 3:
        ax.add_patch(Circle((x, y), marker.scale.x / 2, color=colour))
        return
    q = marker.pose.orientation
    yaw = 2.0 * math.atan2(q.z, q.w)
    a, b = marker.scale.x / 2, marker.scale.y / 2
    cs, sn = math.cos(yaw), math.sin(yaw)
    corners = [(x + cs * u - sn * v, y + sn * u + cs * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))]
    ax.add_patch(Polygon(corners, closed=True, color=colour))


def draw_episode(episode: Episode, out: Path) -> None:
    """The picture: the top-down view and the depth image beside it."""
    plt = pyplot()
    fig, (top, side) = plt.subplots(1, 2, figsize=(14, 6.5), gridspec_kw={"width_ratios": [1.6, 1]})
    for marker in episode.world:
        _draw_marker(top, marker)
    for route in episode.routes[:-1]:
        top.plot(route[:, 0], route[:, 1], color="tab:green", alpha=0.3, linewidth=0.8)
    if episode.routes:
        top.plot(*episode.routes[-1].T, "--", color="tab:green", linewidth=1.2, label="global path")
    for _, fan in episode.fans:
        for m in fan.markers:
            if m.type == 4 and m.points:
                c = m.color
                top.plot([p.x for p in m.points], [p.y for p in m.points], color=(c.r, c.g, c.b),
                         alpha=0.9 if m.ns == "chosen" else 0.35, linewidth=2.0 if m.ns == "chosen" else 0.7)
    if episode.driven:
        xy = np.asarray(episode.driven)
        top.plot(xy[:, 0], xy[:, 1], color="black", linewidth=1.6, label="driven (/odom)")
    top.set_aspect("equal")
    top.autoscale_view()
    top.set_xlabel("x (m, map)")
    top.set_ylabel("y (m)")
    top.legend(loc="upper left", fontsize=8)
    a = episode.about
    top.set_title(f"episode {a.get('episode', '?')}: {a.get('planner', '?')} ({a.get('knowledge', '?')}), "
                  f"{a.get('world', '?')}: {a.get('outcome', '?')} after {a.get('time_s', '?')} s; "
                  f"{len(episode.fans)} candidate fans (blue free, red blocked, green chosen)", fontsize=9)
    if episode.image is not None:
        stamp, depth = episode.image
        shown = side.imshow(depth, cmap="viridis")
        fig.colorbar(shown, ax=side, fraction=0.046, label="depth (m); blank: no return")
        side.set_title(f"{IMAGE} at t = {stamp / 1e9:.1f} s (32FC1)", fontsize=9)
    side.set_axis_off()
    fig.tight_layout()
    save_figure(fig, out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m depthnav.navigate.record_draw", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="RUN/episode_N (the bag directory) or its .mcap file")
    parser.add_argument("--png", type=Path, required=True, help="the picture to write")
    parser.add_argument("--fans", type=int, default=4, help="replannings whose candidates are drawn")
    args = parser.parse_args(argv)
    try:
        if args.fans < 1:
            raise DepthnavError(f"--fans must be at least 1; got {args.fans}")
        draw_episode(read_episode(args.bag, args.fans), args.png)
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"drew {args.bag} to {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
