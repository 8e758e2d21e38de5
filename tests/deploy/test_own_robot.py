"""Your own robot end to end: a simulated recording of another camera read back by `predict`,
and a tilted model refused by `navigate` in one line (its stack simulates level cameras)."""

from __future__ import annotations

import csv

import numpy as np
import yaml

from conftest import assert_one_line_error, cli
from depthnav.camera_info import read_camera_info
from depthnav.deploy.bag import read_recording
from depthnav.deploy.modelfile import load_model
from depthnav.generate import sim_bag
from model_files import rewrite_meta


def _calibration(tmp_path, width: int = 280, height: int = 240, f: float = 277.13):
    path = tmp_path / "camera.yaml"
    path.write_text(yaml.safe_dump({"image_width": width, "image_height": height, "camera_matrix": {
        "rows": 3, "cols": 3, "data": [f, 0, (width - 1) / 2, 0, f, (height - 1) / 2, 0, 0, 1]},
        "distortion_model": "plumb_bob", "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5}}))
    return path


def test_a_simulated_recording_of_a_larger_camera_is_read_back_and_ranked(tmp_path, compact_runs):
    calibration = _calibration(tmp_path)
    bag = tmp_path / "bag"
    assert sim_bag.main(["--camera-info", str(calibration), "--frames", "3", "--out", str(bag)]) == 0
    assert not (tmp_path / "bag.partial").exists()
    info = read_camera_info(f"{bag}:{sim_bag.INFO_TOPIC}")
    assert (info.width, info.height, info.fx) == (280, 240, 277.13)
    out = tmp_path / "frames.csv"
    proc = cli("predict", str(bag), "--model", str(compact_runs.model()), "--csv", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "3 frames of /camera/depth/image_raw, resampled to the model's 140x120" in proc.stdout
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 3 and all(r["n_free"].isdigit() for r in rows)
    # The robot drives 5 cm a frame towards the scene: what it sees only comes nearer.
    frames = read_recording(str(bag), None, load_model(compact_runs.model()).embodiment.camera).frames
    diff = frames[2].depth - frames[0].depth  # the floor's pixels stay as they were
    changed = np.isfinite(diff) & (np.abs(np.nan_to_num(diff)) > 1e-3)
    assert changed.sum() > 50 and (diff[changed] < 0).mean() > 0.95


def test_sim_bag_refuses_an_existing_output_and_bad_frames(tmp_path, capsys):
    calibration = _calibration(tmp_path)
    (tmp_path / "there").mkdir()
    assert sim_bag.main(["--camera-info", str(calibration), "--out", str(tmp_path / "there")]) == 2
    assert sim_bag.main(["--camera-info", str(calibration), "--frames", "0", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("error: ") and "exists" in err[0] and "--frames must be" in err[1]


def test_navigate_refuses_a_tilted_model_in_one_line(tmp_path, compact_runs):
    def tilt(meta):
        meta["generation"]["camera"]["pitch"] = 0.1745
        meta["camera"]["pitch"] = 0.1745

    model = rewrite_meta(compact_runs.model(), tmp_path / "tilted.pt", tilt)
    proc = cli("navigate", "--model", str(model), "--planners", "learned_to_goal", "--barrels", "3", "--scenes", "1",
               "--out", str(tmp_path / "nav"))
    assert_one_line_error(proc, "navigate simulates level cameras inside the robot's height band only")
    assert not (tmp_path / "nav").exists()
