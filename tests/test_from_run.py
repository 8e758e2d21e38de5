"""`depthnav generate --from-run`: a navigate run's recorded states -> a dataset file (schema
version 2). The runs here are real states files (``depthnav.states.write_part`` + ``assemble``,
what `depthnav navigate` writes) in directories with a run's settings files, at tiny sizes."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from conftest import ROOT, TINY, assert_one_line_error, cli, tiny_config
from depthnav import objects
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import GenerateConfig, NavigateConfig, dump_yaml
from depthnav.dataset import (CHECKERS, DEPTH, FROM_RUN, OBJECT_INDEX, POSES, SOLIDS, STATE_SOURCE, STATE_VELOCITY,
                              STATE_WORLD_POSE, label_key, open_dataset, per_sample_keys, stored_config)
from depthnav.errors import DepthnavError
from depthnav.generate.from_run import generate_from_run, plan_from_run
from depthnav.generate.on_policy import FromRunGenerator, rollout_poses
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import SampleGenerator, sample_scene
from depthnav.labels import label_from_collisions
from depthnav.objects import SolidChecker, mjcf_geoms, unpad_solids
from depthnav.scene import world_mjcf
from depthnav.sensor import make_renderer
from depthnav.states import EpisodeStates, assemble, write_part
from depthnav.trajectory import dynamics, trajectory_poses

EMBODIMENT = GenerateConfig()


def walls() -> np.ndarray:
    """The barrel forest's walls around x in [-1, 9], y in [-3, 3]."""
    t, h = 0.1, 1.0
    return np.concatenate([objects.wall(-1 - t, -3 - t / 2, 9 + t, -3 - t / 2, t, h),
                           objects.wall(-1 - t, 3 + t / 2, 9 + t, 3 + t / 2, t, h),
                           objects.wall(-1 - t / 2, -3, -1 - t / 2, 3, t, h),
                           objects.wall(9 + t / 2, -3, 9 + t / 2, 3, t, h)])


def world(*extra: np.ndarray) -> np.ndarray:
    """A walled world with a can, a turned box, a turned table and a pole, plus ``extra``."""
    return np.concatenate([objects.can(3.0, 0.5), objects.box(4.0, -1.0, 0.6, 0.4, 0.5, yaw=0.4),
                           objects.table(2.5, 1.6, 1.0, 0.6, 0.7, yaw=0.3), objects.pole(5.0, 0.2), *extra, walls()])


def make_run(root: Path, episodes: list[tuple[np.ndarray, np.ndarray]], seed: int = 0) -> Path:
    """A navigate run directory holding ``episodes``: each (solids (m, 8), states (R, 6) of
    (time, x, y, heading, v, w)), with its settings files."""
    root.mkdir(parents=True)
    (root / "embodiment.yaml").write_text(dump_yaml(EMBODIMENT))
    (root / "config.yaml").write_text(dump_yaml(NavigateConfig(seed=seed, renderer="analytic")))
    (root / "run.yaml").write_text(yaml.safe_dump({"planners": ["exhaustive"], "k_sweep": None, "models": {},
                                                   "model_sha256": {}}))
    for e, (solids, rows) in enumerate(episodes):
        write_part(root, EpisodeStates(e, "exhaustive", "perception", "forest", "sparse", 3, e, "SUCCEEDED",
                                       np.array([8.0, 0.0]), solids, np.asarray(rows, float).reshape(-1, 6)))
    assemble(root, len(episodes), {"seed": seed, "world": "forest"})
    return root


STATES = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, -0.5, 0.3, 0.4, 0.2], [2.0, 2.0, 0.4, -0.5, 0.6, -0.3],
                   [3.0, 0.5, 1.0, 1.2, 0.2, 0.8], [4.0, 0.8, -2.0, 2.6, 0.5, 0.0]])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Two episodes in two worlds (the second one solid more), 5 + 3 states."""
    second = world(objects.can(1.5, -1.2))
    return make_run(tmp_path_factory.mktemp("runs") / "run", [(world(), STATES), (second, STATES[[1, 3, 4]])])


@pytest.fixture(scope="module")
def from_run_file(run_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "onpolicy.h5"
    generate_from_run(run_dir, out, jitter="0.1,0.1,0.05", overrides=["block_size=3"], progress=False)
    return out


def _arrays(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][:] for k in [DEPTH, "stats/mean", "stats/count", *per_sample_keys("mixed", 2)]}


def reference_poses(v: float, w: float) -> np.ndarray:
    """(A, P, 3) the family from (v, w) by plain RK4 on :func:`depthnav.trajectory.dynamics`."""
    traj, robot = EMBODIMENT.trajectory, EMBODIMENT.robot
    angles = np.linspace(-traj.max_angle, traj.max_angle, traj.n_angles)
    state = np.zeros((len(angles), 8))
    state[:, 3], state[:, 4], state[:, 5] = v, w, traj.lambda0
    out, h = [state[:, :3].copy()], traj.integration_dt
    for _ in range(round(traj.horizon / traj.pose_dt)):
        for _ in range(round(traj.pose_dt / h)):
            k1 = dynamics(state, angles, traj, robot)
            k2 = dynamics(state + h / 2 * k1, angles, traj, robot)
            k3 = dynamics(state + h / 2 * k2, angles, traj, robot)
            k4 = dynamics(state + h * k3, angles, traj, robot)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(state[:, :3].copy())
    return np.stack(out, axis=1)


def test_labels_equal_an_independent_computation(run_dir, tmp_path):
    """Each sample against MuJoCo ray casting of the world from the recorded world pose, the
    trajectories by plain RK4 on the model's dynamics, and the world check in the world frame."""
    out = tmp_path / "plain.h5"
    generate_from_run(run_dir, out, progress=False)
    robot, camera = EMBODIMENT.robot, EMBODIMENT.camera
    worlds = [world(), world(objects.can(1.5, -1.2))]
    checker = SolidChecker(checked_radius(robot), robot.floor_tolerance, robot.height)
    with open_dataset(out) as f:
        assert f.attrs["schema_version"] == 2 and f[DEPTH].shape[0] == 8
        assert np.array_equal(f[STATE_SOURCE][:], [[0, 0], [0, 1], [0, 2], [0, 3], [0, 4], [1, 5], [1, 6], [1, 7]])
        for i, (e, state) in enumerate(f[STATE_SOURCE][:]):
            row = np.concatenate([STATES, STATES[[1, 3, 4]]])[state]
            assert np.array_equal(f[STATE_WORLD_POSE][i], row[1:4]) and np.array_equal(f[STATE_VELOCITY][i], row[4:])
            x, y, th = row[1:4]
            renderer = make_renderer("raycast", robot, camera, 0, mjcf=world_mjcf(mjcf_geoms(worlds[e]), robot, camera))
            seen = renderer.render(None, (x, y, th))
            depth = f[DEPTH][i]
            both = np.isfinite(seen) & np.isfinite(depth)
            assert np.abs(seen[both] - depth[both]).max() < 1e-4
            assert (np.isfinite(seen) != np.isfinite(depth)).mean() < 2e-3
            ref = reference_poses(row[4], row[5])
            c, s = math.cos(th), math.sin(th)
            in_world = np.stack([x + c * ref[..., 0] - s * ref[..., 1], y + s * ref[..., 0] + c * ref[..., 1],
                                 th + ref[..., 2]], axis=-1)
            expected = {"world": label_from_collisions(checker.check(in_world, worlds[e]), ref),
                        "perception": label_from_collisions(
                            PerceptionChecker(ref, robot, camera, EMBODIMENT.labels, precompute=True).check(seen), ref)}
            for name in CHECKERS:
                assert np.array_equal(f[label_key(name, "last_free_index")][i], expected[name].last_free_index), name
                assert np.allclose(f[label_key(name, "last_free_pose")][i], expected[name].last_free_pose, atol=1e-5)
            stored = unpad_solids(f[SOLIDS][i])  # the robot-frame scene: rotated about the pose
            assert np.allclose(stored[:, 1] ** 2 + stored[:, 2] ** 2,
                               (worlds[e][:, 1] - x) ** 2 + (worlds[e][:, 2] - y) ** 2)
        assert f[SOLIDS].shape == (8, len(worlds[1]), 8) and np.isnan(f[SOLIDS][0, -1]).all()
        assert np.array_equal(f[OBJECT_INDEX][5], np.arange(len(worlds[1])))


def test_at_rest_at_the_origin_it_is_the_at_rest_family(tmp_path):
    """A robot standing at the world origin facing +x sees and labels a mixed scene exactly as
    `generate --set scene.family=mixed` does."""
    cfg = tiny_config(samples=3, scene__family="mixed")
    scenes = [sample_scene(cfg, i)[0] for i in range(3)]
    run = make_run(tmp_path / "run", [(s, np.zeros((1, 6))) for s in scenes])
    out = tmp_path / "rest.h5"
    generate_from_run(run, out, progress=False)
    reference = SampleGenerator(cfg).block(0)
    with open_dataset(out) as f:
        assert np.array_equal(f[POSES][:], trajectory_poses(cfg.trajectory, cfg.robot))
        for i in range(3):
            assert np.array_equal(unpad_solids(f[SOLIDS][i]), scenes[i])
        for name in CHECKERS:
            for field in ("last_free_index", "last_free_pose", "distance"):
                assert np.array_equal(f[label_key(name, field)][:], reference[label_key(name, field)]), (name, field)
        assert np.array_equal(f["stats/count"][:], reference["stats_count"])
    assert np.array_equal(rollout_poses(cfg.trajectory, cfg.robot, np.zeros(2)), trajectory_poses(cfg.trajectory, cfg.robot))


def test_speed_and_turn_rate_change_the_trajectories(run_dir, from_run_file):
    rest = rollout_poses(EMBODIMENT.trajectory, EMBODIMENT.robot, np.zeros(2))
    moving = rollout_poses(EMBODIMENT.trajectory, EMBODIMENT.robot, np.array([0.6, -0.3]))
    assert np.abs(moving - rest).max() > 0.1
    assert moving[:, 1, 0].min() > rest[:, 1, 0].max()  # already moving: farther after 0.1 s
    with open_dataset(from_run_file) as f:  # each sample's last free pose lies on its own rollout
        for i in range(f[DEPTH].shape[0]):
            poses = rollout_poses(EMBODIMENT.trajectory, EMBODIMENT.robot, f[STATE_VELOCITY][i])
            last = f[label_key("world", "last_free_index")][i]
            ok = last >= 0
            assert np.array_equal(f[label_key("world", "last_free_pose")][i][ok],
                                  poses[np.arange(len(last)), last][ok].astype(np.float32))


def test_jitter_moves_the_pose_deterministically_and_workers_do_not_matter(run_dir, from_run_file, tmp_path):
    two = tmp_path / "two.h5"
    generate_from_run(run_dir, two, jitter="0.1,0.1,0.05", overrides=["block_size=3"], workers=2, progress=False)
    a, b = _arrays(from_run_file), _arrays(two)
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    moved = a[STATE_WORLD_POSE] - np.concatenate([STATES, STATES[[1, 3, 4]]])[:, 1:4]
    assert (np.abs(moved) > 0).all(axis=1).mean() > 0.5 and np.abs(moved).max() < 1.0
    robot = EMBODIMENT.robot
    start = SolidChecker(checked_radius(robot), robot.floor_tolerance, robot.height)
    with open_dataset(from_run_file) as f:
        for i in range(8):  # the jittered start is free (or the recorded pose was kept)
            scene = unpad_solids(f[SOLIDS][i])
            assert not start.check(np.zeros((1, 3)), scene)[0] or not moved[i].any()
        assert stored_config(f).seed == f.attrs["seed"] and stored_config(f).samples == 8


def test_an_interrupted_run_resumes_and_a_changed_run_is_refused(run_dir, from_run_file, tmp_path):
    out = tmp_path / "resumed.h5"
    plan = plan_from_run(run_dir, jitter="0.1,0.1,0.05", overrides=["block_size=3"])
    partial = PartialRun(partial_dir(out))
    partial.create(plan.manifest)
    partial.write_block(1, FromRunGenerator(plan.cfg, plan.samples, plan.mixed_objects).block(1))
    result = generate_from_run(run_dir, out, jitter="0.1,0.1,0.05", overrides=["block_size=3"], resume=True,
                               progress=False)
    assert result.blocks_reused == 1
    a, b = _arrays(from_run_file), _arrays(out)
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    other = make_run(tmp_path / "other", [(world(), STATES[:4])])
    blocked = tmp_path / "blocked.h5"
    PartialRun(partial_dir(blocked)).create(plan.manifest)
    proc = cli("generate", "--from-run", str(other), "--out", str(blocked), "--set", "block_size=3", "--jitter",
               "0.1,0.1,0.05", "--resume")
    assert_one_line_error(proc, "made from another navigate run")


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad")
    (root / "file").write_text("x")
    (root / "empty").mkdir()
    no_states = make_run(root / "no_states", [(world(), STATES)])
    (no_states / "states.h5").unlink()
    make_run(root / "zero", [(world(), np.zeros((0, 6)))])
    return root


@pytest.mark.parametrize("run, extra, pattern", [
    ("missing", [], "does not exist; give the --out directory of a `depthnav navigate` run"),
    ("file", [], "is a file, not a navigate run directory"),
    ("empty", [], "is not a navigate run directory (no embodiment.yaml)"),
    ("no_states", [], "the run recorded no states"),
    ("zero", [], "recorded no states (its episodes made no replanning)"),
    ("good", ["--every", "0"], "--every 0 must be at least 1"),
    ("good", ["--jitter", "0.1,0.1"], "must be three non-negative numbers"),
    ("good", ["--jitter", "0.1,-1,0"], "must be three non-negative numbers"),
    ("good", ["--jitter", "a,b,c"], "must be three non-negative numbers"),
    ("good", ["--jitter", "1e308,1e308,1e308"], "at most 5,5,3.14159"),  # overflowed to inf poses
    ("good", ["--samples", "5"], "--samples contradicts --from-run"),
    ("good", ["--config", str(TINY)], "--config contradicts --from-run"),
    ("good", ["--set", "robot.radius=0.2"], "only seed, split, renderer"),
    ("good", ["--split", "validation"], "split must be one of train, test"),
])
def test_bad_input_is_one_line(bad_runs, run_dir, tmp_path, run, extra, pattern):
    path = run_dir if run == "good" else bad_runs / run
    out = tmp_path / "x.h5"
    assert_one_line_error(cli("generate", "--from-run", str(path), "--out", str(out), *extra), pattern)
    assert not out.exists() and not partial_dir(out).exists()


def test_a_states_file_of_another_run_is_refused(tmp_path):
    """A states.h5 copied in from a run of another seed (or planners) is not this run's."""
    mine = make_run(tmp_path / "mine", [(world(), STATES)])
    theirs = make_run(tmp_path / "theirs", [(world(), STATES[:3])], seed=4)
    shutil.copy(theirs / "states.h5", mine / "states.h5")
    with pytest.raises(DepthnavError, match="recorded by another run \\(seed 4, this run's 0\\)"):
        plan_from_run(mine)
    with h5py.File(theirs / "states.h5", "r+") as f:  # as navigate records it: run.yaml in the provenance
        f.attrs["provenance"] = json.dumps({"seed": 4, "world": "forest", "run": {"planners": ["dwa"]}})
    with pytest.raises(DepthnavError, match="planners \\['dwa'\\], this run's \\['exhaustive'\\]"):
        plan_from_run(theirs)


def test_the_runs_own_states_file_is_not_an_output(run_dir, tmp_path):
    run = shutil.copytree(run_dir, tmp_path / "run")
    before = (run / "states.h5").read_bytes()
    with pytest.raises(DepthnavError, match="is the run's own states.h5"):
        generate_from_run(run, run / ".." / "run" / "states.h5", overwrite=True, progress=False)
    assert (run / "states.h5").read_bytes() == before and not partial_dir(run / "states.h5").exists()


def test_bad_output_and_options_without_a_run(run_dir, tmp_path):
    assert_one_line_error(cli("generate", "--from-run", str(run_dir), "--out", str(tmp_path / "x.txt")),
                          "should end in .h5")
    assert_one_line_error(cli("generate", "--config", str(TINY), "--out", str(tmp_path / "x.h5"), "--every", "2"),
                          "add --from-run RUN")


def test_open_dataset_checks_the_state_arrays(from_run_file, tmp_path):
    bad = tmp_path / "bad.h5"
    shutil.copy(from_run_file, bad)
    with h5py.File(bad, "r+") as f:
        del f[STATE_VELOCITY]
        f[STATE_VELOCITY] = np.zeros((8, 3))
    with pytest.raises(DepthnavError, match=r"state/velocity has shape \(8, 3\)"):
        open_dataset(bad)
    with h5py.File(bad, "r+") as f:
        del f[STATE_VELOCITY]
    with pytest.raises(DepthnavError, match="missing state/velocity"):
        open_dataset(bad)


def test_inspect_trains_and_evaluates_on_from_run_files(from_run_file, tmp_path):
    """train on one run's file with another run's file as the held-out set (--split test, a seed
    of its own), evaluate on it, and inspect draws a sample's own rollout."""
    proc = cli("inspect", str(from_run_file), "--png", str(tmp_path / "s.png"), "--index", "2")
    assert proc.returncode == 0 and "from run" in proc.stdout and (tmp_path / "s.png").is_file(), proc.stderr
    other = make_run(tmp_path / "other", [(world(objects.can(2.0, -0.4)), STATES[[0, 1, 2, 3]])], seed=0)
    val = tmp_path / "val.h5"
    assert cli("generate", "--from-run", str(other), "--split", "test", "--out", str(val)).returncode == 0
    with open_dataset(val) as f, open_dataset(from_run_file) as g:
        assert f.attrs["seed"] != g.attrs["seed"] and f.attrs["split"] == "test"
    runs = tmp_path / "train"
    proc = cli("train", "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--data", str(from_run_file),
               "--val", str(val), "--out", str(runs), "--arch", "compact", "--epochs", "1")
    assert proc.returncode == 0, proc.stderr
    proc = cli("evaluate", "--checkpoint", str(runs / "best.pt"), "--data", str(val))
    assert proc.returncode == 0, proc.stderr
    assert FROM_RUN in h5py.File(val, "r").attrs


def test_a_real_navigate_run(tmp_path):
    """The states a `depthnav navigate` run recorded (the classical planner, no model) -> a file."""
    run = tmp_path / "nav"
    proc = cli("navigate", "--planners", "exhaustive", "--knowledge", "perception", "--barrels", "3", "--scenes", "1",
               "--renderer", "analytic", "--out", str(run))
    assert proc.returncode == 0 and (run / "states.h5").is_file(), proc.stderr
    out = tmp_path / "nav.h5"
    proc = cli("generate", "--from-run", str(run), "--every", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(run / "states.h5", "r") as states, open_dataset(out) as f:
        assert np.array_equal(f[STATE_WORLD_POSE][:], states["states/pose"][::2])
        assert np.array_equal(f[STATE_VELOCITY][:], states["states/velocity"][::2])
        made = yaml.safe_load(f.attrs[FROM_RUN])
        assert made["planners"] == ["exhaustive"] and made["every"] == 2 and made["world"] == "forest"
        assert f.attrs["renderer"] == "analytic" and stored_config(f).camera == EMBODIMENT.camera
