"""Backdrop walls (``scene.backdrop=walls``): their depth, their collisions, their storage, their
randomness, and files without them staying what they were."""

import math

import h5py
import numpy as np
import pytest
import yaml

from conftest import TINY, assert_one_line_error, assert_same_arrays, cli, dataset_arrays, tiny_config
from depthnav.backdrop import WALL_REACH, cans_as_solids, sample_walls, wall_solid, with_backdrop
from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, RobotConfig, from_dict, load_config
from depthnav.config.backdrop import BACKDROP_WALLS
from depthnav.dataset import BACKDROP, OBJECT_INDEX, OBSTACLES, SOLIDS, config_yaml, open_dataset, stored_config
from depthnav.errors import ConfigError
from depthnav.generate.stage import SampleGenerator, _manifest, generate
from depthnav.labels import label_from_collisions
from depthnav.objects import footprint_distance, footprint_gap, mjcf_geoms, unpad_solids
from depthnav.scene import sample_obstacles, sample_solids, world_mjcf
from depthnav.sensor import backdrop_renderer, make_renderer

SAMPLES = 12
BACK, LEFT, RIGHT = range(3)
HEIGHT, THICKNESS = 2.5, 0.1


def _walled(family="cans"):
    cfg = GenerateConfig()
    cfg.scene.family, cfg.scene.backdrop = family, "walls"
    return cfg


def _walls(**where):
    """A (3, 8) backdrop with the named walls (back=, left=, right=: near-face distances, m)."""
    out = np.full((3, 8), np.nan)
    for name, distance in where.items():
        wall = BACKDROP_WALLS.index(name)
        out[wall] = wall_solid(wall, distance, HEIGHT, THICKNESS)
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Tiny cans and mixed files with walls, and the same runs with the option absent."""
    root = tmp_path_factory.mktemp("backdrop")
    out = {}
    for family in ("cans", "mixed"):
        for walls in ("walls", None):
            extra = {"scene__backdrop": walls} if walls else {}
            out[family, walls] = root / f"{family}_{walls}.h5"
            generate(tiny_config(samples=SAMPLES, scene__family=family, **extra), out[family, walls],
                     workers=1, progress=False)
    return out


@pytest.mark.parametrize("kind, tol", [("raycast", 1e-5), ("analytic", 1e-5), ("gl", 5e-3)])
def test_walls_ahead_and_beside_at_their_hand_computed_depth(kind, tol):
    cfg = _walled()
    cam = cfg.camera
    renderer = backdrop_renderer(kind, cfg.robot, cam, cfg.scene)
    # A back wall 3 m ahead faces the camera: its z-depth is 3 - mount_x on every pixel it fills,
    # the rows above where the floor (z-depth mount_z fy / (v - cy)) comes nearer.
    depth = renderer.render(with_backdrop(np.zeros((0, 8)), _walls(back=3.0)))
    expected = 3.0 - cam.mount_x
    last_wall_row = math.floor(cam.cy + cam.mount_z * cam.fy / expected)
    assert np.abs(depth[:last_wall_row + 1] - expected).max() < tol
    rows = np.arange(last_wall_row + 1, cam.height)
    assert np.abs(depth[rows] - (cam.mount_z * cam.fy / (rows - cam.cy))[:, None]).max() < tol
    # A left wall 1 m aside: column u's ray gains (cx - u) / fx to the left per metre of depth.
    depth = renderer.render(with_backdrop(np.zeros((0, 8)), _walls(left=1.0)))
    for u in (0, 10, 20):
        side = 1.0 / ((cam.cx - u) / cam.fx)
        assert np.abs(depth[:60, u] - side).max() < tol, u
    assert np.isnan(depth[:59, 80:]).all()  # nothing to the right, and above the horizon no floor
    renderer.close()


@pytest.mark.parametrize("family", ["cans", "mixed"])
def test_analytic_and_raycast_agree_and_slots_render_like_a_built_world(family):
    cfg = _walled(family)
    rng = np.random.default_rng(3)
    slots = {kind: backdrop_renderer(kind, cfg.robot, cfg.camera, cfg.scene) for kind in ("analytic", "raycast")}
    for i in range(4):
        if family == "cans":
            objects = cans_as_solids(sample_obstacles(cfg.scene, cfg.robot, rng))
        else:
            objects = sample_solids(cfg.scene, cfg.robot, rng)[0]
        scene = with_backdrop(objects, _walls(back=2.0 + i, left=1.2 + 0.5 * i, right=3.0 - 0.4 * i))
        pose = (0.1 * i, -0.05 * i, 0.1 * i)
        a, b = slots["analytic"].render(scene, pose), slots["raycast"].render(scene, pose)
        assert np.array_equal(np.isnan(a), np.isnan(b)) and np.nanmax(np.abs(a - b)) <= 1e-5
        built = make_renderer("raycast", cfg.robot, cfg.camera, 0, mjcf=world_mjcf(mjcf_geoms(scene), cfg.robot,
                                                                                    cfg.camera))
        assert np.array_equal(b, built.render(None, pose), equal_nan=True)
        assert np.isfinite(a[:40]).mean() > 0.5  # the walls fill the top of the image


def test_gl_and_raycast_agree_away_from_edges_with_walls():
    cfg = _walled()
    gl, ray = (backdrop_renderer(kind, cfg.robot, cfg.camera, cfg.scene) for kind in ("gl", "raycast"))
    rng = np.random.default_rng(0)
    diffs, mismatch = [], 0
    for _ in range(8):
        cans = cans_as_solids(sample_obstacles(cfg.scene, cfg.robot, rng))
        scene = with_backdrop(cans, sample_walls(cfg.scene, cfg.robot, cans, rng))
        a, b = gl.render(scene), ray.render(scene)
        pad = np.pad(b, 1, constant_values=np.nan)
        neigh = np.stack([pad[i:i + 120, j:j + 140] for i in range(3) for j in range(3)])
        smooth = np.all(np.abs(neigh - b) < 0.05, axis=0)
        diffs.append(np.abs(a - b)[smooth])
        mismatch += int(np.isnan(a[smooth]).sum())
    diffs = np.concatenate(diffs)
    assert mismatch == 0 and np.median(diffs) < 2e-3 and np.percentile(diffs, 99.9) < 1e-2
    gl.close()


def test_driving_into_a_side_wall_collides_where_the_robot_reaches_it():
    cfg = _walled()
    gen = SampleGenerator(cfg)
    poses, d, r = gen.poses, 1.0, checked_radius(cfg.robot)
    scene = with_backdrop(np.zeros((0, 8)), _walls(left=d))
    world = label_from_collisions(gen.world.check(poses, scene), poses)
    leftmost, straight = cfg.trajectory.n_angles - 1, cfg.trajectory.n_angles // 2
    # The robot's circle reaches the wall's face y = d once its centre passes y = d - r.
    first = int(np.argmax(poses[leftmost, :, 1] > d - r))
    assert first > 0 and world.last_free_index[leftmost] == first - 1
    assert world.distance[straight] >= cfg.labels.collision_free_threshold
    assert world.distance[0] >= cfg.labels.collision_free_threshold  # the rightmost angle turns away
    # PiPS sees the wall in the image and stops the same trajectory within a pose or two.
    perception = label_from_collisions(gen.perception.check(gen.renderer.render(scene)), poses)
    assert abs(int(perception.last_free_index[leftmost]) - (first - 1)) <= 2
    assert perception.distance[straight] >= cfg.labels.collision_free_threshold


def test_without_the_option_files_are_unchanged(tmp_path, files):
    """The option absent and ``backdrop: none`` (with other wall keys) write the same arrays and
    the same stored config, which names no backdrop key (it loads back as the default)."""
    explicit = tmp_path / "none.h5"
    cfg = tiny_config(samples=SAMPLES, scene__backdrop="none", scene__walls__back_probability=0.3)
    generate(cfg, explicit, workers=1, progress=False)
    assert_same_arrays(explicit, files["cans", None])
    with h5py.File(explicit) as f, h5py.File(files["cans", None]) as g:
        assert f.attrs["config"] == g.attrs["config"] and BACKDROP not in f
        text = f.attrs["config"]
    assert "backdrop" not in text and "walls" not in text
    assert from_dict(GenerateConfig, yaml.safe_load(text)).scene.backdrop == "none"
    assert _manifest(cfg) == _manifest(tiny_config(samples=SAMPLES))  # so a partial run resumes too
    assert "backdrop: walls" in config_yaml(_walled())


@pytest.mark.parametrize("family", ["cans", "mixed"])
def test_walls_keep_the_objects_and_their_own_stream(tmp_path, files, family):
    walled, plain = files[family, "walls"], files[family, None]
    keys = [OBSTACLES] if family == "cans" else [SOLIDS, OBJECT_INDEX]
    with h5py.File(walled) as f, h5py.File(plain) as g:
        for key in keys:  # the same objects as without walls
            assert np.array_equal(f[key][:], g[key][:], equal_nan=True), key
        walls = f[BACKDROP][:]
        assert not np.array_equal(f["depth"][:], g["depth"][:], equal_nan=True)
    again = tmp_path / "again.h5"
    generate(tiny_config(samples=SAMPLES, scene__family=family, scene__backdrop="walls"), again, workers=1,
             progress=False)
    assert_same_arrays(again, walled)  # same seed, same walls (and everything else)
    assert walls.shape == (SAMPLES, 3, 8)
    standing = ~np.isnan(walls[:, :, 0])
    assert standing.any() and not standing.all()
    test = tmp_path / "test.h5"
    generate(tiny_config(samples=SAMPLES, scene__family=family, scene__backdrop="walls", split="test"), test,
             workers=1, progress=False)
    with h5py.File(test) as f:
        assert not np.array_equal(f[BACKDROP][:], walls, equal_nan=True)


@pytest.mark.parametrize("family", ["cans", "mixed"])
def test_a_stored_scene_rebuilds_and_rechecks_to_its_labels(files, family):
    with open_dataset(files[family, "walls"]) as f:
        cfg = stored_config(f)
        gen = SampleGenerator(cfg)
        for i in range(SAMPLES):
            objects = unpad_solids(f[SOLIDS][i]) if family == "mixed" else cans_as_solids(f[OBSTACLES][i])
            scene = with_backdrop(objects, f[BACKDROP][i])
            world = label_from_collisions(gen.world.check(gen.poses, scene), gen.poses)
            assert np.array_equal(world.distance, f["labels/world/distance"][i])
            assert np.array_equal(gen.renderer.render(scene), f["depth"][i], equal_nan=True)


def test_walls_never_come_near_the_robot_or_an_object():
    """Checked by the exact footprint gaps of depthnav.objects, not the walls' own interval test."""
    cfg = _walled("mixed")
    cfg.scene.min_spacing, cfg.scene.walls.back_probability, cfg.scene.walls.side_probability = 0.2, 1.0, 1.0
    cfg.scene.walls.back_distance, cfg.scene.walls.side_distance = (1.0, 5.0), (0.2, 3.0)
    rng = np.random.default_rng(5)
    clear = cfg.robot.radius + cfg.robot.safety_expansion + cfg.scene.robot_clearance
    counts = np.zeros(3)
    for _ in range(60):
        objects = sample_solids(cfg.scene, cfg.robot, rng)[0]
        walls = sample_walls(cfg.scene, cfg.robot, objects, rng)
        for wall in unpad_solids(walls):
            assert footprint_distance(wall, np.zeros(2))[0] >= clear
            assert footprint_gap(wall, objects) > cfg.scene.min_spacing
        counts += ~np.isnan(walls[:, 0])
    assert (counts > 30).all()  # the range mostly leaves room


def test_a_wall_is_left_out_when_nothing_in_its_range_is_free():
    cfg = _walled()
    cfg.scene.walls.back_probability, cfg.scene.walls.back_distance = 1.0, (2.9, 3.1)
    can = cans_as_solids(np.array([[3.0, 4.0, 0.229, 0.737]]))  # far to the side, yet across the range
    rng = np.random.default_rng(0)
    assert np.isnan(sample_walls(cfg.scene, cfg.robot, can, rng)[BACK]).all()
    cfg.scene.walls.back_distance = (3.3, 3.3)  # a fixed distance clear of it stands
    assert sample_walls(cfg.scene, cfg.robot, can, rng)[BACK, 1] == pytest.approx(3.3 + THICKNESS / 2)
    wall = wall_solid(LEFT, 1.5, HEIGHT, THICKNESS)
    assert wall[6] == pytest.approx(THICKNESS / 2) and wall[5] == WALL_REACH and wall[2] > 1.5


def test_sharded_and_two_worker_files_equal_the_one_file(tmp_path, files):
    cfg = tiny_config(samples=SAMPLES, scene__backdrop="walls")
    sharded, two = tmp_path / "sharded.h5", tmp_path / "two.h5"
    generate(cfg, sharded, workers=1, progress=False, shard_size=10)
    generate(cfg, two, workers=2, progress=False)
    for other in (sharded, two):
        assert BACKDROP in dataset_arrays(other)
        assert_same_arrays(other, files["cans", "walls"])


def test_inspect_draws_a_walled_sample(tmp_path, files):
    png = tmp_path / "walls.png"
    proc = cli("inspect", str(files["cans", "walls"]), "--png", str(png), "--index", "1")
    assert proc.returncode == 0, proc.stderr
    assert "backdrop: walls" in proc.stdout and png.stat().st_size > 10_000


@pytest.mark.parametrize("override, message", [
    ("scene.backdrop=room", "scene.backdrop must be one of none, walls"),
    ("scene.walls.back_distance=[6, 2]", "scene.walls.back_distance [6.0, 2.0] is empty"),
    ("scene.walls.side_distance=[-1, 2]", "scene.walls.side_distance [-1.0, 2.0] must be positive"),
    ("scene.walls.side_probability=1.5", "scene.walls.side_probability (1.5) must be a probability in [0, 1]"),
    ("scene.walls.thickness=0", "scene.walls.thickness must be positive"),
    ("scene.walls.side_distance=[0.1, 0.25]", "scene.walls.side_distance [0.1, 0.25] lies inside the robot's start"),
    ("scene.walls.height=0.02", "scene.walls.height (0.02) must exceed robot.floor_tolerance"),
])
def test_bad_backdrop_values_are_one_line_errors(override, message):
    with pytest.raises(ConfigError) as caught:
        load_config(GenerateConfig, TINY, ["scene.backdrop=walls", override])
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_bad_backdrop_stops_the_cli_in_one_line(tmp_path):
    proc = cli("generate", "--config", str(TINY), "--samples", "5", "--out", str(tmp_path / "x.h5"),
               "--set", "scene.backdrop=walls", "--set", "scene.walls.back_probability=2")
    assert_one_line_error(proc, "scene.walls.back_probability (2.0) must be a probability in [0, 1]")
    assert not (tmp_path / "x.h5").exists()


def test_robot_config_is_what_the_walls_clear():
    robot = RobotConfig(radius=0.3)
    cfg = _walled()
    cfg.scene.walls.side_probability, cfg.scene.walls.side_distance = 1.0, (0.1, 0.6)
    walls = sample_walls(cfg.scene, robot, np.zeros((0, 8)), np.random.default_rng(1))
    for wall in (LEFT, RIGHT):
        assert abs(walls[wall, 2]) - THICKNESS / 2 >= robot.radius + robot.safety_expansion + 0.1
