"""Sensor noise through the pipeline: train --augment, evaluate --noise, generate --noise,
inspect/predict --noise and navigate --sensor-noise, on the real tiny files."""

from __future__ import annotations

import csv
import json

import h5py
import numpy as np
import torch

from conftest import assert_one_line_error, cli, tiny_config, train_config
from depthnav.config import NavigateConfig, load_config
from depthnav.config.noise import PRESETS
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import load_checkpoint
from depthnav.learn.data import DepthDataset, read_meta, targets_for
from depthnav.learn.train import train
from depthnav.noise import NoisyRenderer, SensorNoise


def test_augmented_batches_are_fresh_each_epoch_the_same_in_memory_and_keep_the_labels(tiny_dataset):
    meta = read_meta(tiny_dataset, "perception")
    targets = targets_for(meta, "collision_free", 0.05)
    noise = SensorNoise(PRESETS["kinect"], meta.embodiment.camera, "train/augment", seed=3)
    from_file, in_memory = DepthDataset(tiny_dataset, targets, False, noise), DepthDataset(tiny_dataset, targets, True, noise)
    clean = DepthDataset(tiny_dataset, targets)
    batch = [4, 0, 9]
    first, labels = from_file.__getitems__(batch)
    assert torch.equal(labels, clean.__getitems__(batch)[1])
    assert torch.allclose(first, in_memory.__getitems__(batch)[0], equal_nan=True)
    assert torch.allclose(first, from_file.__getitems__(batch)[0], equal_nan=True)  # same epoch, same noise
    assert not torch.allclose(first, clean.__getitems__(batch)[0], equal_nan=True)
    from_file.epoch = 1
    assert not torch.allclose(first, from_file.__getitems__(batch)[0], equal_nan=True)
    single, label = from_file[9]
    assert torch.allclose(single, from_file.__getitems__([9])[0][0], equal_nan=True) and torch.equal(label, labels[2])


def test_train_augment_and_evaluate_noise_end_to_end(tmp_path, tiny_dataset, tiny_val, compact_runs):
    clean, noisy = compact_runs.run("collision_free"), tmp_path / "noisy"  # clean: train(compact, epochs=1)
    train(train_config(arch="compact", epochs=1, augment="kinect"), tiny_dataset, tiny_val, noisy, progress=False)
    ckpt = load_checkpoint(noisy / "best.pt")
    assert ckpt["augment"]["setting"] == "kinect" and ckpt["augment"]["noise"]["axial"] == 1.0
    assert load_checkpoint(clean / "best.pt")["augment"]["setting"] == "none"
    a, b = load_checkpoint(clean / "best.pt")["model"], ckpt["model"]
    assert any(not torch.equal(a[k], b[k]) for k in a)  # the same seed; only the images' noise differs
    js = tmp_path / "eval.json"
    proc = cli("evaluate", "--checkpoint", str(noisy / "best.pt"), "--data", str(tiny_val),
               "--noise", "none,kinect,kinect_heavy", "--json", str(js))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(js.read_text())
    names = [n for n in report["columns"] if n != "baseline (train prior)"]
    assert [n.rsplit("[", 1)[1] for n in names] == ["none]", "kinect]", "kinect_heavy]"]
    assert set(report["noise"]) == {"none", "kinect", "kinect_heavy"}
    assert all(report["info"][n]["trained_with"] == "kinect" for n in names)
    aucs = [report["columns"][n]["roc_auc"] for n in names]
    assert len(set(aucs)) > 1  # the noisy copies changed the outputs
    again = cli("evaluate", "--checkpoint", str(noisy / "best.pt"), "--data", str(tiny_val), "--noise", "kinect")
    assert again.returncode == 0 and f"{report['columns'][names[1]]['roc_auc']:.4f}" in again.stdout  # seeded
    assert_one_line_error(cli("evaluate", "--checkpoint", str(noisy / "best.pt"), "--data", str(tiny_val),
                              "--noise", "kinect,fog"), "--noise 'fog' is neither a preset")
    base = ["train", "--config", "configs/train_tiny.yaml", "--data", str(tiny_dataset), "--val", str(tiny_val),
            "--epochs", "1", "--arch", "compact"]
    assert_one_line_error(cli(*base, "--out", str(tmp_path / "x"), "--augment", "kinect2"),
                          "augment 'kinect2' is neither a preset")
    assert_one_line_error(cli(*base[:-2], "--out", str(tmp_path / "y"), "--augment", "kinect",
                              "--freeze-backbone"), "augment needs full training")
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_generate_noise_stores_noisy_images_with_the_clean_labels(tmp_path):
    clean, noisy = tmp_path / "clean.h5", tmp_path / "noisy.h5"
    generate(tiny_config(samples=12), clean, progress=False)
    generate(tiny_config(samples=12, noise="kinect"), noisy, progress=False)
    with h5py.File(clean) as c, h5py.File(noisy) as n:
        for key in ("labels/perception/distance", "labels/world/distance", "scene/obstacles"):
            assert np.array_equal(c[key][:], n[key][:])
        assert not np.array_equal(c["depth"][:], n["depth"][:], equal_nan=True)
        assert np.isfinite(n["depth"][:]).mean() < np.isfinite(c["depth"][:]).mean()
        prov = json.loads(n.attrs["provenance"])
        assert prov["noise"]["setting"] == "kinect" and prov["noise"]["parameters"]["shadow"] == 1.0
        assert "noise" not in json.loads(c.attrs["provenance"]) and "noise" not in c.attrs["config"]
        assert "noise: kinect" in n.attrs["config"]
        mean = n["stats/mean"][:]  # the statistics are the stored (noisy) images'
        assert not np.allclose(mean, c["stats/mean"][:], equal_nan=True)
    again = tmp_path / "again.h5"
    generate(tiny_config(samples=12, noise="kinect"), again, workers=2, progress=False)
    with h5py.File(noisy) as n, h5py.File(again) as a:
        assert np.array_equal(n["depth"][:], a["depth"][:], equal_nan=True)  # seeded per sample, any workers
    assert_one_line_error(cli("generate", "--config", "configs/generate_tiny.yaml", "--samples", "5", "--out",
                              str(tmp_path / "bad.h5"), "--noise", "foggy"), "noise 'foggy' is neither a preset")
    assert not (tmp_path / "bad.h5").exists()


def test_inspect_and_predict_show_and_use_noisy_copies(tmp_path, tiny_val, compact_runs):
    from depthnav.deploy.predict import predict, read_depth

    model = compact_runs.model("collision_free")  # compact, epochs=1, exported to TorchScript
    png = tmp_path / "p.png"
    proc = cli("predict", f"{tiny_val}:3", "--model", str(model), "--noise", "kinect", "--noise-seed", "2",
               "--png", str(png))
    assert proc.returncode == 0, proc.stderr
    assert "predicted on a noisy copy of the input (kinect, noise seed 2)" in proc.stdout and png.is_file()
    prediction, depth, loaded = predict(model, f"{tiny_val}:3", noise="kinect", noise_seed=2)
    camera = loaded.embodiment.camera
    clean = read_depth(f"{tiny_val}:3", (camera.height, camera.width), loaded.embodiment)
    expected = SensorNoise(PRESETS["kinect"], camera, "predict/noise", 2).image(clean, 0)
    assert np.array_equal(depth, expected, equal_nan=True)
    assert np.allclose(prediction.confidence, loaded.run(expected[None])[0])
    assert_one_line_error(cli("inspect", str(tiny_val), "--noise", "kinect"), "add --png FILE.png")
    ok = cli("inspect", str(tiny_val), "--png", str(tmp_path / "i.png"), "--noise", "kinect_heavy")
    assert ok.returncode == 0 and (tmp_path / "i.png").is_file()


def test_the_robot_sees_and_checks_noisy_images_under_sensor_noise(tmp_path):
    from depthnav.navigate.runner import run_navigation
    from depthnav.navigate.models import ModelSetup
    from depthnav.config import GenerateConfig
    from depthnav.sensor import RaycastDepthRenderer

    embodiment = GenerateConfig()
    renderer = RaycastDepthRenderer(embodiment.robot, embodiment.camera, 2)
    noise = SensorNoise(PRESETS["kinect"], embodiment.camera, "navigate/noise", 0)
    noisy = NoisyRenderer(renderer, noise, 0, 42)
    cans = np.array([[2.0, 0.3, 0.229, 0.737], [3.0, -0.5, 0.229, 0.737]])
    seen = [noisy.render(cans) for _ in range(2)]
    assert np.array_equal(seen[0], noise.image(renderer.render(cans), 0, 42, 1), equal_nan=True)
    assert not np.array_equal(seen[0], seen[1], equal_nan=True)  # image n of the episode: a fresh draw

    rows = {}
    for setting in ("none", "kinect"):
        cfg = load_config(NavigateConfig, None, ["scenes=2", "barrels=[5]", "renderer=raycast",
                                                 f"sensor_noise={setting}", "knowledge=[perception]"])
        rows[setting], _ = run_navigation(cfg, ModelSetup(embodiment, {}), ["exhaustive"], tmp_path / setting,
                                          workers=1, progress=False)
        with open(tmp_path / setting / "episodes.csv") as fh:
            assert {r["sensor_noise"] for r in csv.DictReader(fh)} == {setting}
    # The same scenes, different images: the planner's checks and so its paths changed.
    assert [r["path_length_m"] for r in rows["none"]] != [r["path_length_m"] for r in rows["kinect"]]
    assert_one_line_error(cli("navigate", "--planners", "exhaustive", "--scenes", "1", "--barrels", "3",
                              "--out", str(tmp_path / "bad"), "--sensor-noise", "hazy"),
                          "sensor_noise 'hazy' is neither a preset")
