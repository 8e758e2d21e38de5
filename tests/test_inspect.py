import json

import h5py
import numpy as np

from conftest import cli
from depthnav.camera import project_floor_points
from depthnav.generate.inspect import summarize
from depthnav.config import CameraConfig, RobotConfig
from depthnav.sensor import RaycastDepthRenderer


def test_summary_matches_the_stored_labels(tiny_dataset):
    summary = summarize(tiny_dataset)
    with h5py.File(tiny_dataset, "r") as f:
        p = f["labels/perception/distance"][:] >= 4.0
        w = f["labels/world/distance"][:] >= 4.0
    assert summary.attrs["n_samples"] == 30
    assert np.allclose(summary.checkers["perception"]["collision_free_per_angle"], p.mean(0), atol=1e-4)
    assert summary.checkers["world"]["collision_free_overall"] == w.mean()
    assert sum(summary.checkers["world"]["distance_histogram"]["counts"]) == w.size
    assert summary.disagreement == (p != w).mean()


def test_inspect_prints_the_summary_and_draws_a_sample(tmp_path, tiny_dataset):
    png, js = tmp_path / "s.png", tmp_path / "s.json"
    proc = cli("inspect", str(tiny_dataset), "--png", str(png), "--index", "3", "--json", str(js))
    assert proc.returncode == 0, proc.stderr
    for text in ("30 samples", "schema version 1", "perception", "world", "checkers disagree", "n_cans: 3"):
        assert text in proc.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    assert json.loads(js.read_text())["attrs"]["n_samples"] == 30


def test_inspect_index_out_of_range(tmp_path, tiny_dataset):
    proc = cli("inspect", str(tiny_dataset), "--png", str(tmp_path / "x.png"), "--index", "30")
    assert proc.returncode == 2 and "out of range" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_floor_projection_matches_the_floor_in_the_image():
    camera = CameraConfig()
    depth = RaycastDepthRenderer(RobotConfig(), camera, 0).render(np.zeros((0, 4)))
    points = np.array([[0.7, 0.0], [0.9, 0.35], [1.2, -0.4], [1.6, 0.6], [2.2, -0.9], [3.0, 1.1]])
    uv = project_floor_points(points, camera)
    u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    assert np.all((u >= 0) & (u < camera.width) & (v > camera.cy) & (v < camera.height))
    seen = depth[v, u].astype(np.float64)
    truth = points[:, 0] - camera.mount_x  # a floor point's z-depth
    # The rendered floor at row v lies at z-depth mount_z fy / (v - cy); rounding to the pixel centre
    # moves the row by at most half a pixel, so the depth by at most the change over half a row.
    reach = camera.mount_z * camera.fy
    tol = reach / (v - 0.5 - camera.cy) - reach / (v - camera.cy) + 1e-5
    assert np.all(np.abs(seen - truth) <= tol), (seen, truth, tol)
    # The column: the pixel's ray at that depth lands within half a pixel (plus the depth error) of y.
    lateral = -(u - camera.cx) / camera.fx * seen
    assert np.all(np.abs(lateral - points[:, 1]) <= 0.5 * seen / camera.fx + np.abs(u - camera.cx) / camera.fx * tol)
    behind = project_floor_points(np.array([[camera.mount_x - 0.5, 0.3], [camera.mount_x, 0.0]]), camera)
    assert np.isnan(behind).all()
