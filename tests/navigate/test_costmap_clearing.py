"""Ray-traced clearing of the cost map (planner.costmap.clearing_range), on depth images the
analytic renderer makes of constructed scenes: what moved away is cleared once its place is
seen empty; what stands is never cleared, from any pose, nor a table top or a low box by the
rays passing under or over them; nothing is cleared without a clearing range; a pixel with no
return clears to the range and no farther; the inflation follows the occupancy exactly, checked
against numpy references that share no code with the kernels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from depthnav import objects
from depthnav.analytic_renderer import AnalyticDepthRenderer
from depthnav.camera import ray_slopes
from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.knowledge import CostMapKnowledge, PerceptionKnowledge

EMBODIMENT = GenerateConfig()
ROBOT, CAMERA = EMBODIMENT.robot, EMBODIMENT.camera
COSTMAP = NavigateConfig().planner.costmap
CLEARING = dataclasses.replace(COSTMAP, clearing_range=3.0)
BOUNDS = (-2.0, 8.0, -4.0, 4.0)
EMPTY = np.zeros((0, 8))
HOME = (0.0, 0.0, 0.0)


def render(solids: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """(H, W) float32 depth of ``solids`` (n, 8) and the floor seen from ``pose``."""
    return AnalyticDepthRenderer(ROBOT, CAMERA, 0, solids=solids).render(None, pose)


def cost_map(costmap=CLEARING, **kwargs) -> CostMapKnowledge:
    return CostMapKnowledge(ROBOT, CAMERA, BOUNDS, costmap, **kwargs)


def cells_near(km: CostMapKnowledge, solids: np.ndarray, within: float) -> np.ndarray:
    """(nx, ny) bool: cells whose centre lies within ``within`` metres of a footprint of ``solids``."""
    gi, gj = np.meshgrid(np.arange(km.nx), np.arange(km.ny), indexing="ij")
    centres = np.stack([km.x0 + (gi + 0.5) * km.res, km.y0 + (gj + 0.5) * km.res], axis=-1)
    return objects.footprint_distance(solids, centres).min(axis=-1) <= within


def seen_cells(depth: np.ndarray, pose: tuple[float, float, float], km: CostMapKnowledge) -> np.ndarray:
    """(nx, ny) bool: the cells of the obstacle points of ``depth``, with numpy (range, band, frames)."""
    a, b = ray_slopes(CAMERA)
    with np.errstate(invalid="ignore"):
        v, u = np.nonzero(np.isfinite(depth) & (depth <= km.obstacle_range))
    s = depth[v, u].astype(np.float64)
    z = CAMERA.mount_z + s * b[v]
    band = (z >= km.min_height) & (z <= ROBOT.height)
    lx, ly = CAMERA.mount_x + s[band], s[band] * a[u[band]]
    c, sn = np.cos(pose[2]), np.sin(pose[2])
    ix = np.floor((pose[0] + c * lx - sn * ly - km.x0) / km.res).astype(int)
    iy = np.floor((pose[1] + sn * lx + c * ly - km.y0) / km.res).astype(int)
    out = np.zeros((km.nx, km.ny), bool)
    inside = (ix >= 0) & (ix < km.nx) & (iy >= 0) & (iy < km.ny)
    out[ix[inside], iy[inside]] = True
    return out


def inflation_counts(occupied: np.ndarray, res: float) -> np.ndarray:
    """(nx, ny) how many occupied cells lie within the checked radius (cell centres, half a cell
    of slack) of each cell, one occupied cell at a time."""
    reach = checked_radius(ROBOT) + res / 2
    gi, gj = np.meshgrid(np.arange(occupied.shape[0]), np.arange(occupied.shape[1]), indexing="ij")
    counts = np.zeros(occupied.shape, int)
    for ci, cj in np.argwhere(occupied):
        counts += ((gi - ci) ** 2 + (gj - cj) ** 2) * res ** 2 <= reach ** 2
    return counts


def assert_inflation_follows(km: CostMapKnowledge) -> None:
    counts = inflation_counts(km.occupied, km.res)
    assert np.array_equal(km.counts, counts)
    assert np.array_equal(km.inflated, counts > 0)
    assert np.array_equal(km.occupied, km.voxels != 0)


def test_a_moved_obstacle_is_cleared_once_its_place_is_seen_empty():
    """A can 2.5 m ahead, a wall behind it; the can goes and the same view comes again: its
    cells are free and deflated, and the map is the one the second image alone makes."""
    can, wall = objects.can(2.5, 0.3), objects.wall(3.6, -3.0, 3.6, 3.0)
    km = cost_map()
    km.observe(render(np.concatenate([can, wall]), HOME), HOME)
    its = km.occupied & cells_near(km, can, km.res)
    assert its.sum() >= 8 and km.inflated[its].all()
    empty = render(wall, HOME)  # the can has gone: the same view, the wall behind
    km.observe(empty, HOME)
    assert not km.occupied[its].any() and not km.inflated[its].any()
    fresh = cost_map()
    fresh.observe(empty, HOME)
    assert np.array_equal(km.occupied, fresh.occupied) and np.array_equal(km.inflated, fresh.inflated)
    assert km.occupied.sum() > 50  # the wall stays
    assert_inflation_follows(km)


STATIC = np.concatenate([objects.box(3.0, 0.0, 0.6, 0.4, 0.7, yaw=0.3), objects.cylinder(3.5, 1.2, 0.2, 0.6),
                         objects.low(2.6, -1.0, 0.5, 0.4, 0.08)])
"""A turned box, a cylinder and a low box (8 cm)."""
DRIVE = ([(x, 0.0, 0.0) for x in np.linspace(0.0, 2.2, 12)]  # approach
         + [(2.2, 0.0, h) for h in np.linspace(-1.2, 1.2, 15)]  # turn on the spot
         + [(x, -0.7, 0.0) for x in np.linspace(0.0, 3.0, 12)]  # pass beside, between box and low box
         + [(x, 0.6, 0.2) for x in np.linspace(0.0, 3.0, 12)]
         + [(x, 2.1, -0.5) for x in np.linspace(1.0, 4.0, 10)])  # pass beyond the cylinder, looking back in


def test_b_a_static_obstacle_is_never_cleared():
    """From every pose of the drive, every cell ever marked stays occupied (the low box's sides
    lie on cell borders, so some of its marks fall in the free cells beside it: those too), and
    each object's centre stays in collision."""
    km, thin = cost_map(), cost_map(height_bins=1)
    marked = np.zeros_like(km.occupied)
    centres = np.array([[[3.0, 0.0, 0.0], [3.5, 1.2, 0.0], [2.6, -1.0, 0.0]]])
    for pose in DRIVE:
        depth = render(STATIC, pose)
        km.observe(depth, pose)
        thin.observe(depth, pose)
        assert km.occupied[marked].all(), pose
        marked |= km.occupied
        assert km.collides(centres).all()
    assert marked.sum() > 100 and not (marked & ~cells_near(km, STATIC, 0.03)).any()
    assert_inflation_follows(km)
    # The drive does send rays past them: a 2-D clearing (one height bin) loses cells of the low box.
    assert not thin.occupied[marked & cells_near(km, STATIC[2:], 0.02)].all()


def test_turning_away_keeps_what_leaves_the_view():
    """Turning on the spot, a box leaves the view past the image's side: the rays of the last
    columns pass beside it within a cell, where no neighbour's return can stop them."""
    box = objects.box(2.52, 0.02, 0.5, 0.5, 0.6)
    km = cost_map()
    km.observe(render(box, HOME), HOME)
    its = km.occupied.copy()
    assert its.sum() >= 8
    for side in (1.0, -1.0):
        for heading in np.arange(0.0, 0.8, 0.005):
            pose = (0.0, 0.0, side * float(heading))
            km.observe(render(box, pose), pose)
            assert km.occupied[its].all(), pose


def test_an_obstacle_too_near_to_read_is_kept():
    """Nearer than the camera's min_range a surface reads NaN, as no return does: those rays
    must not clear it. A table's top (0.36-0.40 m) seen from afar, then with its front edge 0.3 m
    ahead of the camera (z-depth), whose rays meeting the top within 0.4 m read NaN."""
    table = objects.table(2.52, 0.0, 1.0, 0.8, 0.40)
    km = cost_map()
    km.observe(render(table, HOME), HOME)
    its = km.occupied & cells_near(km, table[-1:], 0.0)
    near = (2.02 - 0.3 - CAMERA.mount_x, 0.0, 0.0)
    depth = render(table, near)
    assert np.isnan(depth).mean() > 0.3
    km.observe(depth, near)
    assert its.sum() > 20 and km.occupied[its].all()


def test_c_an_overhang_and_a_low_box_are_not_cleared_by_rays_under_or_over_them():
    """Seen from afar, then from close by, where the camera sees neither the table's front edge
    nor the low boxes while its rays pass under the one and over the others (over the sill
    within a centimetre, in the height bin of its top): with height bins their cells stay; a
    2-D clearing (one bin) clears some of them."""
    table = objects.table(2.5, 0.0, 1.0, 0.8, 0.46)  # top 0.42-0.46 m: the robot (0.48 m) hits it
    under = [(1.79, y, h) for y in (-0.25, 0.0, 0.25) for h in (-0.4, 0.0, 0.4)]
    low = objects.low(2.0, 0.0, 0.15, 0.5, 0.08)
    over = [(1.7, 0.0, 0.0), (1.7, 0.15, 0.3), (1.7, -0.15, -0.3)]
    sill = objects.low(1.55, 0.0, 0.08, 0.6, 0.09)  # 1.51-1.59 m, 9 cm high
    skim = [(1.2, 0.0, 0.0)]  # the lowest rows pass 1 mm over its far edge
    for solids, far, close in ((table, (0.5, 0.0, 0.0), under), (low, HOME, over), (sill, (0.7, 0.0, 0.0), skim)):
        kept = {}
        for bins in (16, 1):
            km = cost_map(height_bins=bins)
            km.observe(render(solids, far), far)
            its = km.occupied & cells_near(km, solids[-1:], 0.0)
            assert its.sum() >= 15
            for pose in close:
                km.observe(render(solids, pose), pose)
            kept[bins] = km.occupied[its].mean()
        assert kept[16] == 1.0 and kept[1] < 0.95, kept
    for solids, pose in [(low, p) for p in over] + [(sill, skim[0])]:  # no return of these lies on them
        km = cost_map()
        km.observe(render(solids, pose), pose)
        assert not (km.occupied & cells_near(km, solids, 0.03)).any()


def test_d_without_a_clearing_range_nothing_is_cleared():
    """The same with clearing_range 0: the can stays, and the map is the union of both images'
    marks (numpy's)."""
    can, wall = objects.can(2.5, 0.3), objects.wall(3.6, -3.0, 3.6, 3.0)
    km = cost_map(COSTMAP)
    assert km.voxels is None
    first = render(np.concatenate([can, wall]), HOME)
    km.observe(first, HOME)
    its = km.occupied & cells_near(km, can, km.res)
    empty = render(wall, HOME)
    km.observe(empty, HOME)
    assert its.sum() >= 8 and km.occupied[its].all() and km.inflated[its].all()
    assert np.array_equal(km.occupied, seen_cells(first, HOME, km) | seen_cells(empty, HOME, km))


@pytest.mark.parametrize("reach, near_cleared", [(3.0, True), (2.0, False)])
def test_e_a_pixel_with_no_return_clears_to_the_clearing_range_and_no_farther(reach, near_cleared):
    """Two boxes above the camera (0.33-0.45 m), 2.2 and 3.2 m ahead of it: once gone, the rays
    through them have no return (nothing above the floor), so they clear to the clearing range."""
    near = objects.box(2.3, 0.35, 0.3, 0.3, 0.12, z_bottom=0.33)
    far = objects.box(3.3, -0.35, 0.3, 0.3, 0.12, z_bottom=0.33)
    km = cost_map(dataclasses.replace(COSTMAP, clearing_range=reach))
    km.observe(render(np.concatenate([near, far]), HOME), HOME)
    near_cells = km.occupied & cells_near(km, near, km.res)
    far_cells = km.occupied & cells_near(km, far, km.res)
    assert near_cells.sum() >= 5 and far_cells.sum() >= 5
    depth = render(EMPTY, HOME)
    assert np.isnan(depth[:int(CAMERA.cy) + 1]).all()  # no return above the horizon
    km.observe(depth, HOME)
    assert km.occupied[far_cells].all()
    assert not km.occupied[near_cells].any() if near_cleared else km.occupied[near_cells].all()


def test_each_image_marks_what_it_sees_and_inflation_follows_exactly():
    """Objects appear, move and go between images: after every image its own obstacle cells are
    occupied (cleared first, then marked), the counts and the inflation equal numpy's from the
    occupied cells, and ``clear`` empties the map in place."""
    rng = np.random.default_rng(5)
    km = cost_map()
    arrays, cleared = (km.occupied, km.inflated), 0
    for step in range(8):
        scene = np.concatenate([objects.can(rng.uniform(1.0, 3.5), rng.uniform(-1.5, 1.5)) for _ in range(3)]
                               + [objects.table(rng.uniform(1.5, 3.0), rng.uniform(-1.0, 1.0), 0.9, 0.6, 0.44)])
        pose = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.4, 0.4)))
        depth = render(scene, pose)
        before = km.occupied.copy()
        km.observe(depth, pose, t=0.5 * step)
        cleared += (before & ~km.occupied).sum()
        assert km.occupied[seen_cells(depth, pose, km)].all()
        assert_inflation_follows(km)
    assert cleared > 20
    km.clear()
    assert not km.occupied.any() and not km.inflated.any() and not km.voxels.any() and not km.counts.any()
    assert km.occupied is arrays[0] and km.inflated is arrays[1]
    fresh = cost_map()
    km.observe(depth, pose)
    fresh.observe(depth, pose)
    assert np.array_equal(km.occupied, fresh.occupied) and np.array_equal(km.inflated, fresh.inflated)


def test_observe_takes_the_time_and_ignores_it():
    """Both knowledges take the episode's simulated time ``t`` (the memory's), which changes
    nothing here; ``clear`` works without a clearing range too."""
    depth = render(objects.can(2.0, 0.0), HOME)
    pips = PerceptionKnowledge(ROBOT, CAMERA, EMBODIMENT.labels)
    pips.observe(depth, HOME, t=3.0)
    assert pips.depth is depth
    for costmap in (COSTMAP, CLEARING):
        a, b = cost_map(costmap), cost_map(costmap)
        a.observe(depth, HOME)
        b.observe(depth, HOME, t=12.5)
        assert np.array_equal(a.inflated, b.inflated) and a.occupied.any()
    a = cost_map(COSTMAP)
    a.observe(depth, HOME)
    a.clear()
    assert not a.occupied.any() and not a.inflated.any()
