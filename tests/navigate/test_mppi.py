"""MPPI on real cost-map knowledge whose inflated cells are filled by hand."""

from __future__ import annotations

import math

import numpy as np

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.knowledge import CostMapKnowledge
from depthnav.navigate.local import wrap
from depthnav.navigate.local.mppi import MPPIPlanner, clip_controls, rollout

EMBODIMENT = GenerateConfig()
SAMPLES = 300  # fewer than the default 1000, for speed


def setup(seed: int = 0, samples: int = SAMPLES) -> tuple[NavigateConfig, CostMapKnowledge, MPPIPlanner]:
    cfg = NavigateConfig()
    cfg.planner.mppi.samples = samples
    f = cfg.forest
    knowledge = CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, (*f.world_x, *f.world_y), cfg.planner.costmap)
    return cfg, knowledge, MPPIPlanner(cfg.planner, EMBODIMENT, knowledge, f.goal, seed)


def fill(knowledge: CostMapKnowledge, centre: tuple[float, float], outer: float, inner: float = -1.0) -> None:
    """Mark inflated the cells whose centres lie between ``inner`` and ``outer`` metres of ``centre``."""
    i, j = np.meshgrid(np.arange(knowledge.nx), np.arange(knowledge.ny), indexing="ij")
    x, y = knowledge.x0 + (i + 0.5) * knowledge.res, knowledge.y0 + (j + 0.5) * knowledge.res
    d = np.hypot(x - centre[0], y - centre[1])
    knowledge.inflated |= (d <= outer) & (d > inner)


def aim(planner: MPPIPlanner, target: tuple[float, float]) -> np.ndarray:
    t = np.array(target, dtype=float)
    planner.set_target(t, np.zeros(2), t)
    return t


def drive(planner: MPPIPlanner, replans: int, steps: int) -> tuple[np.ndarray, list]:
    """Replan ``replans`` times, following each plan for ``steps`` poses, as the episode does."""
    pose, v, w = np.zeros(3), 0.0, 0.0
    plans = []
    for _ in range(replans):
        plan = planner.plan(np.zeros((1, 1)), tuple(pose), v, w)
        assert plan is not None
        plans.append(plan)
        k = min(steps, len(plan.poses) - 1)
        pose = plan.poses[k].copy()
        v, w = (float(x) for x in plan.velocities[k])
    return pose, plans


def test_the_plan_avoids_an_obstacle_on_the_line_to_the_target():
    cfg, knowledge, planner = setup()
    fill(knowledge, (2.0, 0.0), EMBODIMENT.robot.radius + EMBODIMENT.robot.safety_expansion + 0.229)
    target = aim(planner, (4.0, 0.0))
    plan = planner.plan(np.zeros((1, 1)), (0.0, 0.0, 0.0), 0.0, 0.0)
    assert plan is not None
    assert not knowledge.collides(plan.poses[None]).any()
    assert np.linalg.norm(plan.poses[-1, :2] - target) < np.linalg.norm(target)
    assert plan.checked == SAMPLES + 1
    assert planner.last_checked == SAMPLES + 1
    assert set(planner.last_timings) == {"inference", "generation", "checking", "fallback"} and planner.last_timings["inference"] == 0.0
    assert plan.candidates.ndim == 3 and len(plan.candidates) <= 50
    assert np.array_equal(plan.poses[0], (0.0, 0.0, 0.0))
    steps = round(cfg.planner.mppi.horizon / EMBODIMENT.trajectory.pose_dt)
    assert len(plan.poses) <= steps + 1 and plan.velocities.shape == (len(plan.poses), 2)
    pose, plans = drive(planner, 8, round(cfg.planner.cartesian_period / EMBODIMENT.trajectory.pose_dt))
    assert not any(knowledge.collides(p.poses[None]).any() for p in plans)
    assert np.linalg.norm(pose[:2] - target) < np.linalg.norm(target)


def test_in_free_space_the_plan_heads_at_the_target():
    cfg, _, planner = setup()
    target = aim(planner, (3.0, 3.0))
    pose, plans = drive(planner, 6, round(cfg.planner.cartesian_period / EMBODIMENT.trajectory.pose_dt))
    end = plans[-1].poses[-1]
    error = float(wrap(end[2] - math.atan2(target[1] - end[1], target[0] - end[0])))
    assert abs(error) < 0.2
    assert np.linalg.norm(pose[:2] - target) < np.linalg.norm(target) - 0.25


def test_the_robot_limits_hold():
    _, _, planner = setup()
    aim(planner, (0.0, 3.0))  # a sharp turn from rest
    r, dt = EMBODIMENT.robot, EMBODIMENT.trajectory.pose_dt
    pose, v, w = np.zeros(3), 0.3, -0.5
    for _ in range(3):
        plan = planner.plan(np.zeros((1, 1)), tuple(pose), v, w)
        assert plan is not None
        vel = plan.velocities
        assert np.allclose(vel[0], (v, w))
        assert (vel[:, 0] >= 0).all() and (vel[:, 0] <= r.max_speed + 1e-12).all()
        assert (np.abs(vel[:, 1]) <= r.max_turn_rate + 1e-12).all()
        assert (np.abs(np.diff(vel[:, 0])) <= r.max_accel * dt + 1e-9).all()
        assert (np.abs(np.diff(vel[:, 1])) <= r.max_turn_accel * dt + 1e-9).all()
        assert np.allclose(rollout(tuple(pose), vel[None, 1:], dt)[0], plan.poses)  # the poses follow the model
        pose, v, w = plan.poses[-1].copy(), float(vel[-1, 0]), float(vel[-1, 1])


def test_clipping_and_rollout():
    r, dt = EMBODIMENT.robot, EMBODIMENT.trajectory.pose_dt
    wild = np.array([[[5.0, 10.0], [-3.0, -10.0], [0.3, 0.0]]])
    clipped = clip_controls(wild, 0.0, 0.0, r, dt)[0]
    assert np.allclose(clipped[:, 0], [r.max_accel * dt, 0.0, min(0.3, r.max_accel * dt)])
    assert np.allclose(clipped[:, 1], [r.max_turn_accel * dt, 0.0, 0.0])
    arc = rollout((1.0, 2.0, 0.5), np.array([[[0.5, 1.0]] * 10]), dt)[0]  # a circle of radius 0.5
    centre = np.array([1.0 - 0.5 * math.sin(0.5), 2.0 + 0.5 * math.cos(0.5)])
    assert np.allclose(np.linalg.norm(arc[:, :2] - centre, axis=1), 0.5)
    assert np.isclose(arc[-1, 2], 0.5 + 1.0)


def test_the_same_seed_gives_the_same_plan():
    plans = []
    for seed in (3, 3, 4):
        _, knowledge, planner = setup(seed)
        fill(knowledge, (2.0, 0.3), 0.4)
        aim(planner, (4.0, 0.0))
        plans.append(planner.plan(np.zeros((1, 1)), (0.0, 0.0, 0.0), 0.2, 0.0))
    assert np.array_equal(plans[0].poses, plans[1].poses) and np.array_equal(plans[0].velocities, plans[1].velocities)
    assert not np.array_equal(plans[0].candidates, plans[2].candidates)


def test_a_blocked_surrounding_gives_no_plan():
    _, knowledge, planner = setup()
    fill(knowledge, (0.0, 0.0), 1.0)  # the robot stands in inflated cells: every sample collides at once
    aim(planner, (4.0, 0.0))
    assert planner.plan(np.zeros((1, 1)), (0.0, 0.0, 0.0), 0.0, 0.0) is None
    assert planner.solution is None
    # Walled in by a ring it can stop inside (0.23 m from 0.5 m/s): it plans, and the plan stays
    # inside, free of the ring.
    _, knowledge, planner = setup()
    fill(knowledge, (0.0, 0.0), 0.9, 0.5)
    aim(planner, (4.0, 0.0))
    plan = planner.plan(np.zeros((1, 1)), (0.0, 0.0, 0.0), 0.5, 0.0)
    assert plan is not None and planner.solution is not None
    assert not knowledge.collides(plan.poses[None]).any()
    assert np.linalg.norm(plan.poses[:, :2], axis=1).max() < 0.5 + knowledge.res
