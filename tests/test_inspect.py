import json

import h5py
import numpy as np

from conftest import run_cli
from depthnav.camera import project_floor_points
from depthnav.generate.inspect import summarize
from depthnav.config import CameraConfig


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
    proc = run_cli("inspect", str(tiny_dataset), "--png", str(png), "--index", "3", "--json", str(js))
    assert proc.returncode == 0, proc.stderr
    for text in ("30 samples", "schema version 1", "perception", "world", "checkers disagree", "n_cans: 3"):
        assert text in proc.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    assert json.loads(js.read_text())["attrs"]["n_samples"] == 30


def test_inspect_index_out_of_range(tmp_path, tiny_dataset):
    proc = run_cli("inspect", str(tiny_dataset), "--png", str(tmp_path / "x.png"), "--index", "30")
    assert proc.returncode == 2 and "out of range" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_floor_projection_matches_the_floor_in_the_image():
    camera = CameraConfig()
    uv = project_floor_points(np.array([[2.0, 0.0], [1.0, 0.5]]), camera)
    assert uv[0, 0] == camera.cx
    assert uv[0, 1] == camera.cy + camera.fy * camera.mount_z / (2.0 - camera.mount_x)
    assert uv[1, 0] < camera.cx  # a point to the left appears left of centre
