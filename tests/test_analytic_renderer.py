"""The analytic renderer against MuJoCo's mj_multiRay (the raycast renderer), image for image, on
every scene family and world, at the start pose and at poses chosen to be hard (inside and beside
objects, along walls, under table tops), plus closed-form scenes and whole generate runs."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from conftest import ROOT, TINY, dataset_arrays, tiny_config
from depthnav import objects
from depthnav.analytic_renderer import FLOOR_HALF, AnalyticDepthRenderer, primitives
from depthnav.camera import pixel_rays
from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.generate.stage import generate
from depthnav.navigate.drive_parts import scene_mjcf
from depthnav.navigate.runner import EpisodeRunner
from depthnav.navigate.worlds import episode_world
from depthnav.navigate.worlds.world_file import load_world_file
from depthnav.scene import (FLOOR_HALF_SIZE, build_mixed_model, place_solids, sample_obstacles, sample_solids,
                            world_mjcf)
from depthnav.sensor import RENDERERS, make_renderer

EMB = GenerateConfig()
CAMERA, ROBOT = EMB.camera, EMB.robot
TOL = 1e-5  # metres


def assert_same_depth(mine: np.ndarray, ref: np.ndarray, what: object) -> None:
    """Same NaN pattern and every depth within TOL (the contract with the raycast renderer)."""
    assert mine.dtype == np.float32 and mine.shape == (CAMERA.height, CAMERA.width)
    assert np.array_equal(np.isnan(mine), np.isnan(ref)), (what, np.argwhere(np.isnan(mine) != np.isnan(ref))[:5])
    assert np.nanmax(np.abs(mine - ref), initial=0.0) <= TOL, what


def _hard_poses(solids: np.ndarray, bounds: tuple[float, float, float, float], rng: np.random.Generator,
                n: int = 12) -> list[tuple[float, float, float]]:
    """Poses (x, y, heading) uniform in ``bounds``, beside and inside solids, and with the camera
    on the long axis of the longest boxes (walls seen edge-on)."""
    x0, x1, y0, y1 = bounds
    poses = [(rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-math.pi, math.pi)) for _ in range(n)]
    for s in solids[rng.integers(len(solids), size=n)]:
        poses.append((s[1] + rng.normal(0, 0.3), s[2] + rng.normal(0, 0.3), rng.uniform(-math.pi, math.pi)))
    poses.append((solids[0, 1], solids[0, 2], 0.3))  # the camera near the centre of a solid
    for s in solids[np.argsort(-solids[:, 5])[:3]]:  # along each long box, from beyond its end
        heading = s[7] + math.pi * rng.integers(2)
        cam = s[1:3] - (s[5] + 0.5) * np.array([math.cos(heading), math.sin(heading)])
        poses.append((cam[0] - CAMERA.mount_x * math.cos(heading), cam[1] - CAMERA.mount_x * math.sin(heading),
                      heading))
    return poses


def _world_file(tmp: Path) -> Path:
    path = tmp / "lab.yaml"
    path.write_text("bounds: {x: [0, 8], y: [0, 6]}\nwalls: [{x0: 4, y0: 0, x1: 4, y1: 3.5}]\nobjects:\n"
                    "  - {kind: box, x: 2, y: 2, length: 0.6, width: 0.4, height: 0.8, yaw: 0.3}\n"
                    "  - {kind: table, x: 6, y: 4.5, length: 1.2, width: 0.7, height: 0.42}\n"
                    "  - {kind: can, x: 2, y: 4.5}\n  - {kind: pole, x: 5, y: 3}\n"
                    "  - {kind: low, x: 6, y: 1.5, length: 0.8, width: 0.5, yaw: 0.7}\n"
                    "episodes: [{start: [1, 1, 0], goal: [7, 5]}]\n")
    return path


def _world(name: str, tmp: Path):
    if name == "world_file":
        return load_world_file(_world_file(tmp), ROBOT, 0.05).episode_world(0)
    cfg = load_config(NavigateConfig, None, [f"world={name}"])
    return episode_world(cfg, ROBOT, "sparse", 15, 0) if name == "forest" else episode_world(cfg, ROBOT, "-", 0, 0)


@pytest.mark.parametrize("name", ["forest", "sector_sparse", "sector_dense", "world_file"])
def test_worlds_render_as_mj_multiray_renders_them(name, tmp_path):
    scene = _world(name, tmp_path)
    raycast = make_renderer("raycast", ROBOT, CAMERA, 0, scene_mjcf(scene, EMB))
    nav = load_config(NavigateConfig, None, ["renderer=analytic"])
    analytic = EpisodeRunner(nav, EMB, {}).renderers.renderer(scene)  # the navigate runner's own construction
    assert isinstance(analytic, AnalyticDepthRenderer)
    poses = [scene.start] + _hard_poses(scene.solids, scene.bounds, np.random.default_rng(len(name)))
    seen = 0
    for pose in poses:
        mine = analytic.render(None, pose)
        assert_same_depth(mine, raycast.render(None, pose), (name, pose))
        seen += np.isfinite(mine).sum()
    assert seen > 0.3 * len(poses) * mine.size


@pytest.mark.parametrize("config", ["generate.yaml", "generate_tiny.yaml"])
def test_cans_scenes_render_as_mj_multiray_renders_them(config):
    cfg = load_config(GenerateConfig, ROOT / "configs" / config, [])
    raycast = make_renderer("raycast", cfg.robot, cfg.camera, cfg.scene.n_cans)
    analytic = make_renderer("analytic", cfg.robot, cfg.camera, cfg.scene.n_cans)
    rng = np.random.default_rng(3)
    for i in range(16):
        cans = sample_obstacles(cfg.scene, cfg.robot, rng)
        pose = (0.0, 0.0, 0.0) if i < 4 else (rng.uniform(-0.5, 5), rng.uniform(-3, 3),
                                              rng.uniform(-math.pi, math.pi))
        if i == 15:  # the camera inside a can, and then beside it
            pose = (cans[0, 0] - cfg.camera.mount_x, cans[0, 1], 0.0)
        assert_same_depth(analytic.render(cans, pose), raycast.render(cans, pose), (i, pose))
        assert_same_depth(analytic.render(None, pose), raycast.render(None, pose), (i, "again"))


def test_mixed_scenes_render_as_mj_multiray_renders_them():
    cfg = load_config(GenerateConfig, TINY, ["scene.family=mixed"])
    raycast = make_renderer("raycast", cfg.robot, cfg.camera, 0, mixed_objects=cfg.scene.max_objects)
    analytic = make_renderer("analytic", cfg.robot, cfg.camera, 0, mixed_objects=cfg.scene.max_objects)
    rng = np.random.default_rng(4)
    for i in range(16):
        solids = sample_solids(cfg.scene, cfg.robot, rng)[0]
        padded = np.concatenate([solids[:2], np.full((3, 8), np.nan), solids[2:]])  # a stored scene's padding
        pose = (0.0, 0.0, 0.0) if i < 4 else _hard_poses(solids, (-0.5, 5.0, -3.0, 3.0), rng, 1)[i % 3]
        assert_same_depth(analytic.render(padded, pose), raycast.render(padded, pose), (i, pose))


def test_constructed_edge_cases_render_as_mj_multiray_renders_them():
    """Rays through cap rims and box edges, faces at the camera's height, a camera inside a box,
    on a face and under a table top, boxes at right angles, yaws MuJoCo's compiler rounds to 0, and
    the floor plane's edges."""
    rays, z = pixel_rays(CAMERA), CAMERA.mount_z
    origin = np.array([CAMERA.mount_x, 0.0, z])
    rng = np.random.default_rng(5)
    edges = []
    for v, u in zip(rng.integers(0, CAMERA.height, 8), rng.integers(0, CAMERA.width, 8)):
        p = origin + rng.uniform(1, 4) * rays[v, u]
        if p[2] > 0.05:  # a cylinder whose top rim, or a box whose top edge, the ray meets exactly
            edges.append(objects.cylinder(p[0] + 0.2, p[1], 0.2, p[2]) if v % 2
                         else objects.box(p[0] + 0.1, p[1], 0.2, 0.2, p[2]))
    yaws = [1e-7, -1e-7, 1.5e-6, 2.5e-6, math.pi / 2, math.pi, 2 * math.pi, -math.pi / 2]
    turned = [objects.box(6.0, y, 0.3, 0.6, 0.8, yaw=w) for y, w in zip(np.linspace(-3, 3, 8), yaws)]
    level = [objects.box(2.5, -0.5, 0.4, 0.4, z), objects.cylinder(3.0, 0.8, 0.2, z),  # tops at the camera
             objects.table(4.0, 1.5, 1.2, 0.8, 0.44), np.array([[1, 3.0, -1.5, z, 0.6, 0.5, 0.3, 0.0]])]
    solids = np.concatenate(edges + turned + level)
    poses = [(0.0, 0.0, 0.0), (2.5 - CAMERA.mount_x, -0.5, 0.0), (2.3 - CAMERA.mount_x, -0.5, 0.0),
             (4.0, 1.5, 0.1), (4.0, 1.7, math.pi), (3.0 - CAMERA.mount_x, -1.5, 0.0), (0.0, 0.0, 1e-7),
             (47.5, 0.0, 0.0), (-48.0, 49.0, 2.5)]  # the floor's edges in view
    poses += [(rng.uniform(0, 6), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)) for _ in range(8)]
    mjcf = world_mjcf(objects.mjcf_geoms(solids), ROBOT, CAMERA)
    raycast_world = make_renderer("raycast", ROBOT, CAMERA, 0, mjcf)
    analytic_world = make_renderer("analytic", ROBOT, CAMERA, 0, solids=solids)
    raycast_slots = make_renderer("raycast", ROBOT, CAMERA, 0, mixed_objects=30)
    analytic_slots = make_renderer("analytic", ROBOT, CAMERA, 0, mixed_objects=30)
    for pose in poses:
        assert_same_depth(analytic_world.render(None, pose), raycast_world.render(None, pose), ("world", pose))
        assert_same_depth(analytic_slots.render(solids, pose), raycast_slots.render(solids, pose), ("slots", pose))


def test_frames_are_mujocos_geom_xmat():
    """The kernel's box frames are MuJoCo's, bit for bit: of a compiled world (near-identity
    quaternions snapped to the body's frame) and of the mixed model's slots (never snapped)."""
    yaws = np.concatenate([np.random.default_rng(6).uniform(-7, 7, 200),
                           [0.0, 1e-7, -9e-7, 3e-6, math.pi, 2 * math.pi]])
    solids = np.concatenate([objects.box(1.0, 2.0, 0.5, 0.3, 1.0, yaw=y) for y in yaws])
    model = mujoco.MjModel.from_xml_string(world_mjcf(objects.mjcf_geoms(solids), ROBOT, CAMERA))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    slots = build_mixed_model(ROBOT, CAMERA, len(yaws) // 5 + 1)
    place_solids(slots, solids)
    slot_data = mujoco.MjData(slots)
    mujoco.mj_kinematics(slots, slot_data)
    ids = [mujoco.mj_name2id(slots, mujoco.mjtObj.mjOBJ_GEOM, f"mixbox{i}") for i in range(len(yaws))]
    for snap, xmat in ((True, data.geom_xmat[1:1 + len(yaws)]), (False, slot_data.geom_xmat[ids])):
        prims = primitives(solids, snap)
        mine = np.zeros((len(yaws), 9))
        mine[:, [0, 1, 3, 4, 8]] = prims[:, 7:12]
        assert np.array_equal(mine, xmat), snap
    assert not np.array_equal(primitives(solids, True), primitives(solids, False))  # the snap matters


def test_a_wall_and_the_floor_in_closed_form():
    """A wall across the view 3 m ahead: every pixel is the wall's face depth, the floor's
    mount_z / (-slope) or NaN, as computed here by hand."""
    wall = objects.box(3.05, 0.0, 0.1, 4.0, 1.0)  # face at x = 3.0, 1 m high, y in [-2, 2]
    depth = make_renderer("analytic", ROBOT, CAMERA, 0, solids=wall).render(None, (0.0, 0.0, 0.0))
    a = -(np.arange(CAMERA.width) - CAMERA.cx) / CAMERA.fx
    b = -(np.arange(CAMERA.height) - CAMERA.cy) / CAMERA.fy
    face = 3.0 - CAMERA.mount_x
    on_wall = (np.abs(face * a)[None, :] <= 2.0) & (CAMERA.mount_z + face * b[:, None] <= 1.0)
    with np.errstate(divide="ignore"):
        floor = np.where(b < 0, CAMERA.mount_z / -b, np.inf)[:, None] * np.ones(CAMERA.width)
    expected = np.where(on_wall & (face < floor), face, floor)
    expected[(expected < CAMERA.min_range) | (expected > CAMERA.max_range)] = np.nan
    assert_same_depth(depth, expected.astype(np.float32), "wall")
    assert np.isfinite(depth).sum() > 0.5 * depth.size and np.nanmax(depth) == pytest.approx(face, abs=1e-6)


def test_the_renderer_is_registered_and_an_empty_scene_is_the_floor():
    assert "analytic" in RENDERERS and FLOOR_HALF == FLOOR_HALF_SIZE
    for cfg_type in (GenerateConfig, NavigateConfig):
        assert load_config(cfg_type, None, ["renderer=analytic"]).renderer == "analytic"
    empty = make_renderer("analytic", ROBOT, CAMERA, 0)  # navigate's up-front check builds this
    raycast = make_renderer("raycast", ROBOT, CAMERA, 0)
    assert_same_depth(empty.render(np.zeros((0, 4))), raycast.render(np.zeros((0, 4))), "empty")
    empty.close()


@pytest.mark.parametrize("family", ["cans", "mixed"])
def test_generate_gives_raycasts_labels(tmp_path, family):
    """A tiny generate run with --renderer analytic gives the labels of --renderer raycast exactly."""
    files = {}
    for renderer in ("raycast", "analytic"):
        cfg = tiny_config(samples=20, renderer=renderer, scene__family=family)
        files[renderer] = dataset_arrays(generate(cfg, tmp_path / f"{renderer}.h5", workers=1, progress=False).out)
    a, b = files["analytic"], files["raycast"]
    labels = [k for k in a if k.startswith("labels/")]
    assert len(labels) >= 6 and sorted(a) == sorted(b)
    for key in labels:
        assert np.array_equal(a[key], b[key]), key
    assert np.array_equal(np.isnan(a["depth"]), np.isnan(b["depth"]))
    assert np.nanmax(np.abs(a["depth"] - b["depth"])) <= TOL
    assert (a["labels/perception/distance"] < 4.0).any()  # the scenes block some trajectories
