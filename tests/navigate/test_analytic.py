"""Navigation pieces checked against SciPy, hand computations and episodes built to end one way."""

import math

import numpy as np
import pytest
from scipy.stats import binomtest, norm

from depthnav.config import GenerateConfig, NavigateConfig
from conftest import forest_episode
from depthnav.navigate.geometry import to_local, to_world
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.local import make_planner
from depthnav.navigate.local.critics import Scored
from depthnav.navigate.local.sampling import SamplingPlanner
from depthnav.navigate.report import wilson
from depthnav.trajectory import departure_angles
from depthnav.sensor import make_renderer

EMBODIMENT = GenerateConfig()
TERMS = ("goal_heading", "path_heading", "path_distance", "goal_distance", "obstacle")
TOUCH = 0.229 + EMBODIMENT.robot.radius  # barrel and bumper touch at this centre distance (no safety expansion)


def test_wilson_interval_matches_scipy():
    for n in (1, 2, 3, 5, 10, 17, 50, 120):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            # SciPy's exact quantile gives SciPy's interval to rounding...
            assert wilson(k, n, z=norm.ppf(0.975)) == pytest.approx((ci.low, ci.high), abs=1e-12)
            # ...and the default z = 1.96 is 3.6e-5 above it; the bounds move by less than 0.3
            # per unit of z, so they stay within 2e-5.
            lo, hi = wilson(k, n)
            assert abs(lo - ci.low) < 2e-5 and abs(hi - ci.high) < 2e-5, (k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0  # clamped: at k = 0 the formula rounds to -3e-17
    assert all(math.isnan(b) for b in wilson(0, 0))


def _planner(weights: dict[str, float]) -> SamplingPlanner:
    cfg = NavigateConfig()
    for term in TERMS:
        setattr(cfg.planner.score, term, weights.get(term, 0.0))
    knowledge = make_knowledge("perception", EMBODIMENT, cfg.forest.bounds, cfg.planner.costmap)
    return make_planner("exhaustive", cfg.planner, EMBODIMENT, knowledge, (6.0, 2.0))


def _score(planner: SamplingPlanner, ends: np.ndarray, free: np.ndarray) -> np.ndarray:
    """The planner's critics on evaluation poses (C, 3) with free shares (C,)."""
    return planner.critics.total(Scored(ends[:, None], 1.0 - free, planner.target))


# End poses (x, y, heading) and free shares, with the goal at (6, 2); path heading atan(1/3).
PATH = math.atan(1 / 3)
ENDS = np.array([
    [3.0, 0.0, 0.0],
    [0.0, 2.0, math.pi / 2],
    [6 + 2 * math.cos(0.1), 2 + 2 * math.sin(0.1), math.pi - 0.1],  # the goal lies behind, at -pi + 0.1
    [6.0, -1.0, -3.0],  # both headings wrap
    [9.0, 3.0, PATH + 2 * math.pi],  # on the path line, past the goal, heading unwrapped
])
FREE = np.array([1.0, 0.25, 0.5, 0.0, 0.7])
BY_HAND = {
    "goal_heading": [math.atan2(2, 3), math.pi / 2, 0.2, 1.5 * math.pi - 3.0, math.pi],
    "path_heading": [PATH, math.pi / 2 - PATH, math.pi - 0.1 - PATH, 2 * math.pi - 3.0 - PATH, 0.0],
    "path_distance": [6 / math.sqrt(40), 12 / math.sqrt(40), 2 * math.sin(PATH - 0.1), 18 / math.sqrt(40), 0.0],
    "goal_distance": [math.sqrt(13), 6.0, 2.0, 3.0, math.sqrt(10)],
    "obstacle": [0.0, 0.75, 0.5, 1.0, 0.3],
}


@pytest.mark.parametrize("term", TERMS)
def test_each_score_term_by_hand(term):
    planner = _planner({term: 2.5})
    cost = _score(planner, ENDS.copy(), FREE.copy())
    assert cost == pytest.approx(2.5 * np.array(BY_HAND[term]), abs=1e-9)


def test_score_is_the_weighted_sum_of_the_terms():
    weights = {"goal_heading": 1.0, "path_heading": 0.3, "path_distance": 0.7, "goal_distance": 1.5, "obstacle": 3.0}
    expected = sum(w * np.array(BY_HAND[t]) for t, w in weights.items())
    planner = _planner(weights)
    scored = Scored(ENDS[:, None], 1.0 - FREE, planner.target)
    assert _score(planner, ENDS.copy(), FREE.copy()) == pytest.approx(expected, abs=1e-9)
    each = planner.critics.costs(scored)  # every critic's own weighted cost, by name
    assert sorted(each) == sorted(TERMS)
    for term, w in weights.items():
        assert each[term] == pytest.approx(w * np.array(BY_HAND[term]), abs=1e-9)


class StraightAhead:
    """A stand-in best_angle model that always rates the straight-ahead angle highest."""

    def __init__(self) -> None:
        self.angles = departure_angles(EMBODIMENT.trajectory)
        self.calls = 0

    def run(self, depth: np.ndarray) -> np.ndarray:
        assert depth.shape == (1, EMBODIMENT.camera.height, EMBODIMENT.camera.width)
        self.calls += 1
        return -np.abs(self.angles)[None]


@pytest.mark.parametrize("offset, outcome", [(0.0, "COLLISION"), (TOUCH - 0.01, "COLLISION"),
                                             (TOUCH + 0.01, "SUCCEEDED")])
def test_naive_planner_drives_straight_into_a_barrel(offset, outcome):
    """The naive planner executes its angle unchecked; the bumper is the true footprint, so a barrel
    inside the safety expansion but outside the footprint is grazed, not hit."""
    cfg = NavigateConfig()
    barrels = np.array([[3.0, offset, 0.229, 0.737]])
    model = StraightAhead()
    knowledge = make_knowledge("perception", EMBODIMENT, cfg.forest.bounds, cfg.planner.costmap)
    planner = make_planner("naive", cfg.planner, EMBODIMENT, knowledge, cfg.forest.goal, model)
    result = forest_episode(cfg, EMBODIMENT, planner, barrels, "raycast")
    assert result.outcome == outcome and model.calls == result.replannings > 0
    assert result.trajectories_checked == 0
    path = result.path
    assert np.abs(path[:, 1]).max() < 1e-6 and np.all(np.diff(path[:, 0]) >= 0)  # straight ahead
    gap = np.hypot(path[:, 0] - 3.0, path[:, 1] - offset)
    assert result.time == pytest.approx((len(path) - 1) * EMBODIMENT.trajectory.pose_dt)
    if outcome == "COLLISION":
        last_step = np.hypot(*(path[-1, :2] - path[-2, :2]))
        assert np.all(gap[:-1] >= TOUCH) and TOUCH - last_step < gap[-1] < TOUCH  # stopped at first touch
    else:
        assert TOUCH < gap.min() < TOUCH + EMBODIMENT.robot.safety_expansion


def test_timeout_ends_an_episode_that_is_still_moving():
    cfg = NavigateConfig(timeout=2.0)
    knowledge = make_knowledge("perception", EMBODIMENT, cfg.forest.bounds, cfg.planner.costmap)
    planner = make_planner("exhaustive", cfg.planner, EMBODIMENT, knowledge, cfg.forest.goal)
    result = forest_episode(cfg, EMBODIMENT, planner, np.zeros((0, 4)), "raycast")
    assert result.outcome == "TIMED_OUT"
    assert cfg.timeout <= result.time < cfg.timeout + EMBODIMENT.trajectory.pose_dt + 1e-9
    assert result.path_length > 0.2 and result.path[-1, 0] < 2.0  # under way, far from the goal


def test_world_and_local_frames_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(20):
        frame = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4))
        local = np.column_stack([rng.uniform(-3, 3, 30), rng.uniform(-3, 3, 30), rng.uniform(-4, 4, 30)])
        world = to_world(local, frame)
        assert to_local(world, frame) == pytest.approx(local, abs=1e-12)
        assert to_world(to_local(local, frame), frame) == pytest.approx(local, abs=1e-12)
        # Rigid: distances between points are kept.
        assert np.linalg.norm(world[1:, :2] - world[:1, :2], axis=1) == pytest.approx(
            np.linalg.norm(local[1:, :2] - local[:1, :2], axis=1))
    frame = (1.0, 2.0, math.pi / 2)
    assert to_world(np.array([[1.0, 0.0, 0.0]]), frame) == pytest.approx(np.array([[1.0, 3.0, math.pi / 2]]))
    assert to_world(np.array([[0.0, 1.0, 0.5]]), frame) == pytest.approx(np.array([[0.0, 2.0, math.pi / 2 + 0.5]]))
    assert to_local(np.array([[1.0, 3.0, math.pi / 2]]), frame) == pytest.approx(np.array([[1.0, 0.0, 0.0]]))


@pytest.mark.parametrize("fallback", ["none", "widen", "exhaustive"])
def test_the_fallback_is_reached_when_every_learned_candidate_is_rejected(fallback):
    """A barrel 2.2 m dead ahead: the k = 5 most confident (straightest) angles are all stopped
    short of the required 2 m free; widening reaches the outer angles that pass it."""
    from depthnav.navigate.drive_parts import scene_mjcf
    from depthnav.navigate.worlds.forest import forest_world

    cfg = NavigateConfig()
    cfg.planner.score.min_free_distance = 2.0
    cfg.planner.learned.fallback = fallback
    scene = forest_world(cfg.forest, np.array([[2.2, 0.0, 0.229, 0.737]]))
    renderer = make_renderer("raycast", EMBODIMENT.robot, EMBODIMENT.camera, 0, scene_mjcf(scene, EMBODIMENT))
    depth = renderer.render(None, (0.0, 0.0, 0.0))
    knowledge = make_knowledge("perception", EMBODIMENT, cfg.forest.bounds, cfg.planner.costmap)
    knowledge.observe(depth, (0.0, 0.0, 0.0))
    planner = make_planner("learned_gaussian", cfg.planner, EMBODIMENT, knowledge, cfg.forest.goal, StraightAhead())
    plan = planner.plan(depth, (0.0, 0.0, 0.0), 0.0, 0.0)
    if fallback == "none":
        assert plan is None
        return
    assert plan is not None and abs(plan.poses[-1, 1]) > 0.2  # round the barrel
    if fallback == "widen":
        assert 5 < plan.checked < 51 and plan.checked % 5 == 0  # stages of k until one survives
    else:
        assert plan.checked == 5 + cfg.planner.exhaustive.angles
