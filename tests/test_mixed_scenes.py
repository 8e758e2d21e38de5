"""The mixed scene family (``scene.family=mixed``): sampling, the slot model, labels, storage, training."""

import h5py
import mujoco
import numpy as np
import pytest

from conftest import TINY, assert_one_line_error, cli, tiny_config, train_config
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import GenerateConfig, RobotConfig, from_dict
from depthnav.dataset import (DEPTH, OBJECT_INDEX, OBSTACLES, SOLIDS, config_yaml, open_dataset,
                              per_sample_keys, stored_config)
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import SampleGenerator, _manifest, generate
from depthnav.labels import label_from_collisions
from depthnav.objects import (BOX, CYLINDER, SolidChecker, footprint_distance, footprints_overlap,
                              mjcf_geoms, table)
from depthnav.scene import sample_solids, world_mjcf
from depthnav.sensor import make_renderer, scene_renderer
from depthnav.trajectory import trajectory_poses

SAMPLES = 24


def _mixed(**overrides):
    return tiny_config(samples=SAMPLES, scene__family="mixed", **overrides)


def _arrays(path):
    with h5py.File(path, "r") as f:
        keys = [DEPTH, "stats/mean", "stats/std", "stats/count", *per_sample_keys("mixed")]
        return {k: f[k][:] for k in keys}


@pytest.fixture(scope="module")
def mixed_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("mixed") / "mixed.h5"
    generate(_mixed(), out, workers=1, progress=False)
    return out


def _objects(solids, owner):
    """A stored sample's objects: a list of (m, 8) solids, padding dropped."""
    return [solids[owner == i] for i in range(owner.max() + 1)] if (owner >= 0).any() else []


def _kind_of(obj):
    """Which library kind made an object, from its solids (sizes as objects.sample_object draws them)."""
    if len(obj) == 5:
        return "table"
    kind, _, _, _, top, a, _, _ = obj[0]
    if kind == CYLINDER:
        return "can" if (a, top) == (0.229, 0.737) else "pole" if a <= 0.05 else "cylinder"
    return "low" if top <= 0.12 else "box"


def test_one_and_two_workers_write_the_same_file_and_it_reads_back(tmp_path, mixed_file):
    two = tmp_path / "two.h5"
    generate(_mixed(), two, workers=2, progress=False)
    a, b = _arrays(mixed_file), _arrays(two)
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    with open_dataset(mixed_file) as f:
        assert f.attrs["schema_version"] == 1 and OBSTACLES not in f
        assert f[SOLIDS].shape == (SAMPLES, 25, 8) and f[SOLIDS].dtype == np.float64
        assert f[OBJECT_INDEX].shape == (SAMPLES, 25) and f[OBJECT_INDEX].dtype == np.int16
        assert stored_config(f) == _mixed()
        # Sample 0 is rebuilt from the file alone: its stored (padded) solids re-render the image.
        cfg = stored_config(f)
        depth = scene_renderer(cfg.renderer, cfg.robot, cfg.camera, cfg.scene).render(f[SOLIDS][0])
        assert np.array_equal(depth, f[DEPTH][0], equal_nan=True)


def test_resume_gives_the_uninterrupted_file(tmp_path, mixed_file):
    out = tmp_path / "resumed.h5"
    cfg = _mixed()
    run = PartialRun(partial_dir(out))
    run.create(_manifest(cfg))
    run.write_block(1, SampleGenerator(cfg).block(1))
    assert generate(cfg, out, workers=1, resume=True, progress=False).blocks_reused == 1
    a, b = _arrays(mixed_file), _arrays(out)
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def test_scenes_are_spaced_clear_of_the_robot_and_varied(mixed_file):
    with open_dataset(mixed_file) as f:
        cfg = stored_config(f)
        solids, owner = f[SOLIDS][:], f[OBJECT_INDEX][:]
    scene, robot = cfg.scene, cfg.robot
    assert np.array_equal(np.isnan(solids).all(axis=2), owner == -1)
    assert not np.isnan(solids[owner >= 0]).any()
    seen, counts = set(), []
    for s, o in zip(solids, owner):
        used = o[o >= 0]
        assert np.array_equal(used, np.sort(used)) and np.all(o[len(used):] == -1)
        objects = _objects(s, o)
        counts.append(len(objects))
        for i, obj in enumerate(objects):
            seen.add(_kind_of(obj))
            centre = obj[:, 1:3].mean(axis=0)
            assert scene.x_range[0] - 1e-9 <= centre[0] <= scene.x_range[1] + 1e-9
            assert scene.y_range[0] - 1e-9 <= centre[1] <= scene.y_range[1] + 1e-9
            start_gap = footprint_distance(obj, np.zeros(2)).min() - robot.radius - robot.safety_expansion
            assert start_gap >= scene.robot_clearance
            for other in objects[i + 1:]:
                assert not footprints_overlap(obj, other, scene.min_spacing)
    assert min(counts) >= scene.min_objects and max(counts) <= scene.max_objects and len(set(counts)) > 2
    assert {"table", "box", "low", "pole"} <= seen and len(seen) >= 5, seen


def test_world_labels_are_the_solid_checker_on_the_stored_solids(mixed_file):
    with open_dataset(mixed_file) as f:
        cfg = stored_config(f)
        poses = f["trajectories/poses"][:]
        solids = f[SOLIDS][:]
        index = f["labels/world/last_free_index"][:]
        distance = f["labels/world/distance"][:]
        perception = f["labels/perception/distance"][:]
    checker = SolidChecker(checked_radius(cfg.robot), cfg.robot.floor_tolerance, cfg.robot.height)
    for i, s in enumerate(solids):
        labels = label_from_collisions(checker.check(poses, s[~np.isnan(s[:, 0])]), poses)
        assert np.array_equal(labels.last_free_index, index[i]) and np.array_equal(labels.distance, distance[i])
    assert 0.1 < (distance >= 4.0).mean() < 0.95 and 0.1 < (perception >= 4.0).mean() < 0.95


@pytest.mark.parametrize("kind", ["raycast", "gl"])
def test_slot_model_renders_exactly_like_a_freshly_built_model(kind):
    robot, cfg = RobotConfig(), GenerateConfig().scene
    camera = GenerateConfig().camera
    cfg.family = "mixed"
    slots = make_renderer(kind, robot, camera, 0, mixed_objects=cfg.max_objects)
    rng = np.random.default_rng(11)
    scenes = [sample_solids(cfg, robot, rng)[0] for _ in range(6)]
    scenes.append(table(1.6, 0.2, 1.3, 0.8, 0.44, yaw=0.4))  # an overhang right ahead
    for pose, solids in zip([(0.0, 0.0, 0.0), (0.3, -0.2, 0.25)] * 4, scenes):
        slots.render(scenes[0][::-1])  # something else first: every slot must be moved back
        a = slots.render(solids, pose)
        fresh = make_renderer(kind, robot, camera, 0, mjcf=world_mjcf(mjcf_geoms(solids), robot, camera))
        b = fresh.render(None, pose)
        assert np.isfinite(b).sum() > 3000 and np.array_equal(a, b, equal_nan=True)
        # The bounding volumes ray casting uses match the compiled ones, box for box.
        for code, prefix in ((BOX, "mixbox"), (CYLINDER, "mixcyl")):
            rows = np.flatnonzero(solids[:, 0] == code)
            ids_a = [mujoco.mj_name2id(slots.model, mujoco.mjtObj.mjOBJ_GEOM, f"{prefix}{j}") for j in range(len(rows))]
            ids_b = [mujoco.mj_name2id(fresh.model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{j}") for j in rows]
            assert np.allclose(slots.model.geom_aabb[ids_a], fresh.model.geom_aabb[ids_b])
            assert np.allclose(slots.model.geom_rbound[ids_a], fresh.model.geom_rbound[ids_b])
        fresh.close()
    # With nothing placed every slot is parked out of sight: the empty world's image.
    empty = make_renderer(kind, robot, camera, 0, mjcf=world_mjcf("", robot, camera))
    assert np.array_equal(slots.render(np.zeros((0, 8))), empty.render(None), equal_nan=True)
    slots.close()
    empty.close()


def test_a_table_overhang_is_blocked_by_both_checkers():
    cfg = GenerateConfig()
    cfg.scene.family = "mixed"
    robot, camera = cfg.robot, cfg.camera
    # Legs 0.4 m either side of the straight path (the robot's checked radius is 0.198 m), so
    # only the top, 0.40 to 0.44 m high (camera 0.297 m, robot top 0.48 m), is in the way.
    tab = table(2.0, 0.0, 1.2, 0.9, 0.44)
    poses = trajectory_poses(cfg.trajectory, robot)
    straight = cfg.trajectory.n_angles // 2
    world = SolidChecker(checked_radius(robot), robot.floor_tolerance, robot.height)
    renderer = scene_renderer("gl", robot, camera, cfg.scene)
    perception = PerceptionChecker(poses, robot, camera, cfg.labels)
    labels = {"world": label_from_collisions(world.check(poses, tab), poses),
              "perception": label_from_collisions(perception.check(renderer.render(tab)), poses)}
    edge = 2.0 - 0.6 - checked_radius(robot)  # where the robot's front meets the top's edge
    for name, lab in labels.items():
        x = lab.last_free_pose[straight, 0]
        assert lab.distance[straight] < cfg.labels.collision_free_threshold, name
        assert edge - 0.15 < x <= edge + 1e-6, (name, x)
    # The legs alone leave the straight path free for both: the top is what blocks it.
    for collides in (world.check(poses, tab[:4]), perception.check(renderer.render(tab[:4]))):
        legs = label_from_collisions(collides, poses)
        assert legs.distance[straight] >= cfg.labels.collision_free_threshold
    renderer.close()


def test_a_mixed_file_trains_unchanged(tmp_path, mixed_file):
    from depthnav.learn.train import train

    val = tmp_path / "val.h5"
    generate(tiny_config(samples=12, split="test", scene__family="mixed"), val, workers=1, progress=False)
    result = train(train_config(arch="compact", epochs=1), mixed_file, val, tmp_path / "run", progress=False)
    assert result.epochs_run == 1 and np.isfinite(result.history[-1]["val_loss"])


def test_cans_configs_store_what_they_always_did():
    text = config_yaml(GenerateConfig())
    assert "family" not in text and "kinds" not in text and "objects" not in text
    assert from_dict(GenerateConfig, __import__("yaml").safe_load(text)) == GenerateConfig()
    assert "family: mixed" in config_yaml(_mixed())


@pytest.mark.parametrize("sets, message", [
    (["scene.kinds=[can,chair,sofa]"], "scene.kinds has unknown kind(s) 'chair', 'sofa'; use any of can, cylinder"),
    (["scene.min_objects=6", "scene.max_objects=3"], "scene.min_objects (6) must be at most scene.max_objects (3)"),
    (["scene.max_objects=51"], "scene.max_objects (51) must be at most 50"),
])
def test_bad_mixed_values_are_one_line_errors(tmp_path, sets, message):
    args = [a for s in ["scene.family=mixed", *sets] for a in ("--set", s)]
    proc = cli("generate", "--config", str(TINY), "--samples", "5", "--out", str(tmp_path / "x.h5"), *args)
    assert_one_line_error(proc, message)
    assert not (tmp_path / "x.h5").exists()
