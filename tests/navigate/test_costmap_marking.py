"""The cost map's compiled marking against a numpy reference that shares none of its code: the
same cells marked and inflated, image after image, for float32 and float64 images."""

import numpy as np
import pytest

from depthnav.camera import ray_slopes
from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.knowledge import CostMapKnowledge

EMBODIMENT = GenerateConfig()
COSTMAP = NavigateConfig().planner.costmap
BOUNDS = (0.0, 12.0, 0.0, 12.0)


def reference_cells(depth: np.ndarray, pose: tuple[float, float, float], km: CostMapKnowledge) -> set:
    """The cells a return of ``depth`` marks, with numpy: range, height band, robot then world frame."""
    cam, robot = EMBODIMENT.camera, EMBODIMENT.robot
    a, b = ray_slopes(cam)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth <= COSTMAP.obstacle_range)
    v, u = np.nonzero(valid)
    s = depth[v, u].astype(np.float64)
    z = cam.mount_z + s * b[v]
    band = (z >= max(robot.floor_tolerance, COSTMAP.min_height)) & (z <= robot.height)
    lx, ly = cam.mount_x + s[band] * 1.0, s[band] * a[u[band]]
    c, sn = np.cos(pose[2]), np.sin(pose[2])
    ix = np.floor((pose[0] + c * lx - sn * ly - km.x0) / km.res).astype(int)
    iy = np.floor((pose[1] + sn * lx + c * ly - km.y0) / km.res).astype(int)
    inside = (ix >= 0) & (ix < km.nx) & (iy >= 0) & (iy < km.ny)
    return set(zip(ix[inside].tolist(), iy[inside].tolist()))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_marking_equals_the_numpy_reference(dtype):
    rng = np.random.default_rng(3)
    km = CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, BOUNDS, COSTMAP)
    marked: set = set()
    reach = checked_radius(EMBODIMENT.robot) + km.res / 2
    for _ in range(6):
        depth = rng.uniform(0.3, 7.0, (EMBODIMENT.camera.height, EMBODIMENT.camera.width)).astype(dtype)
        depth[rng.random(depth.shape) < 0.2] = np.nan
        depth[:, :4] = dtype(COSTMAP.obstacle_range)  # returns exactly at the range limit count
        pose = (float(rng.uniform(0, 12)), float(rng.uniform(0, 12)), float(rng.uniform(-np.pi, np.pi)))
        marked |= reference_cells(depth, pose, km)
        km.observe(depth, pose)
        assert set(zip(*np.nonzero(km.occupied))) == marked
    # Inflation: every cell within the checked radius (cell centres, half a cell of slack) of a mark.
    cells = np.array(sorted(marked))
    gi, gj = np.nonzero(np.ones((km.nx, km.ny), bool))
    near = np.zeros((km.nx, km.ny), bool)
    for ci, cj in cells:
        d2 = ((gi - ci) ** 2 + (gj - cj) ** 2) * km.res ** 2
        near[gi[d2 <= reach ** 2], gj[d2 <= reach ** 2]] = True
    assert np.array_equal(km.inflated, near)
    assert 50 < len(marked) < km.nx * km.ny / 4  # the images did mark, and not everything
