import math

import numpy as np
import pytest

from depthnav.config import CameraConfig, RobotConfig
from depthnav.errors import DepthnavError
from depthnav.sensor import GLDepthRenderer, RaycastDepthRenderer, make_renderer

ROBOT, CAMERA = RobotConfig(), CameraConfig()
CENTRE = (59, 69)  # a pixel just above and left of the optical axis


@pytest.mark.parametrize("kind, tol", [("raycast", 1e-5), ("gl", 5e-3)])
def test_can_dead_ahead_at_its_analytic_depth(kind, tol):
    renderer = make_renderer(kind, ROBOT, CAMERA, 1)
    depth = renderer.render(np.array([[2.5, 0.0, 0.229, 0.737]]))
    assert depth.shape == (120, 140) and depth.dtype == np.float32
    v, u = CENTRE
    y = -(u - CAMERA.cx) / CAMERA.fx  # lateral offset per metre of depth
    # Ray x = mount_x + s, y = s * a meets the circle of radius r about (2.5, 0).
    a, dx, r = y, CAMERA.mount_x - 2.5, 0.229
    qa, qb, qc = 1 + a * a, dx, dx * dx - r * r
    expected = (-qb - math.sqrt(qb * qb - qa * qc)) / qa
    assert depth[v, u] == pytest.approx(expected, abs=tol)


@pytest.mark.parametrize("kind, tol", [("raycast", 1e-5), ("gl", 5e-3)])
def test_floor_rows_and_sky_follow_the_geometry(kind, tol):
    depth = make_renderer(kind, ROBOT, CAMERA, 1).render(np.array([[40.0, 0.0, 0.2, 0.5]]))
    for v in (80, 100, 119):  # floor: z-depth = mount_z * fy / (v - cy)
        expected = CAMERA.mount_z * CAMERA.fy / (v - CAMERA.cy)
        assert np.nanmax(np.abs(depth[v] - expected)) < tol
    assert np.isnan(depth[:60]).all()  # at and above the horizon nothing is within 5 m
    first_floor_row = math.ceil(CAMERA.cy + CAMERA.mount_z * CAMERA.fy / CAMERA.max_range)  # 68
    assert np.isnan(depth[60:first_floor_row]).all()  # floor beyond max_range
    assert np.isfinite(depth[first_floor_row:]).all()


def test_out_of_range_returns_are_nan():
    depth = make_renderer("raycast", ROBOT, CAMERA, 1).render(np.array([[0.4, 0.0, 0.15, 0.737]]))
    assert np.isnan(depth[55:65, 60:80]).all()  # the can's face is 0.25-0.4 m away: below min_range


def test_gl_and_raycast_agree_away_from_edges():
    rng = np.random.default_rng(0)
    gl, ray = GLDepthRenderer(ROBOT, CAMERA, 3), RaycastDepthRenderer(ROBOT, CAMERA, 3)
    diffs, mismatch = [], 0
    for _ in range(20):
        obstacles = np.column_stack([rng.uniform(1, 5, 3), rng.uniform(-2, 2, 3), np.full(3, 0.229), np.full(3, 0.737)])
        a, b = gl.render(obstacles), ray.render(obstacles)
        # Away from edges: every pixel of the 3x3 neighbourhood valid and within 5 cm of the centre.
        pad = np.pad(b, 1, constant_values=np.nan)
        neigh = np.stack([pad[i:i + 120, j:j + 140] for i in range(3) for j in range(3)])
        smooth = np.all(np.abs(neigh - b) < 0.05, axis=0)
        diffs.append(np.abs(a - b)[smooth])
        mismatch += int(np.sum(np.isnan(a[smooth])))
    diffs = np.concatenate(diffs)
    assert mismatch == 0
    assert np.median(diffs) < 2e-3      # metres: the GL renderer polygonises the cylinders
    assert np.percentile(diffs, 99.9) < 1e-2


def test_offcentre_intrinsics_need_the_raycaster():
    with pytest.raises(DepthnavError, match="use --renderer analytic"):
        GLDepthRenderer(ROBOT, CameraConfig(cx=60.0), 1)
    depth = RaycastDepthRenderer(ROBOT, CameraConfig(cx=60.0), 1).render(np.array([[2.5, 0.0, 0.229, 0.737]]))
    assert np.isfinite(depth[60, 60])
