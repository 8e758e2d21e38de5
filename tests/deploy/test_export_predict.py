import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch

from conftest import TINY, assert_one_line_error, cli
from depthnav.config import GenerateConfig, load_config
from depthnav.learn.checkpoint import load_checkpoint, model_from_checkpoint
from depthnav.learn.model import scores
from depthnav.deploy.export import export
from depthnav.deploy.modelfile import load_model
from depthnav.deploy.predict import predict, read_depth
from depthnav.goal import gaussian_goal_bias, to_goal_angles

FORMATS = [("torchscript", ".pt"), ("export", ".pt2"), ("onnx", ".onnx")]


@pytest.fixture(scope="module")
def runs(compact_runs):
    """One short compact run per head (the session's): head -> best.pt."""
    return {head: compact_runs.checkpoint(head) for head in ("collision_free", "best_angle", "regression")}


@pytest.mark.parametrize("fmt, suffix", FORMATS)
@pytest.mark.parametrize("head", ["collision_free", "best_angle", "regression"])
def test_every_head_exports_in_every_format_with_parity(tmp_path, runs, tiny_val, head, fmt, suffix):
    out = tmp_path / f"m{suffix}"
    result = export(runs[head], out, fmt)
    assert out.is_file() and result.samples == 8
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # one self-contained file, nothing beside it
    model = load_model(out)
    assert model.meta["head"] == head and model.meta["image_size"] == [120, 140]
    assert len(model.meta["angles"]) == 51 and model.meta["threshold"] == 4.0
    assert {"camera", "labels", "schema_version", "training_metrics", "config", "provenance"} <= model.meta.keys()
    assert model.embodiment == load_config(GenerateConfig, TINY, ["samples=30"])  # the training data's embodiment
    with h5py.File(tiny_val, "r") as f:
        depth = f["depth"][5:12]  # held-out images beyond the 8 the exporter verified with
    y = model.run(depth)
    assert y.shape == ((7,) if head == "regression" else (7, 51))
    # Parity with the network rebuilt from the checkpoint, independently of the exporter's own checks.
    net = model_from_checkpoint(load_checkpoint(runs[head]))
    with torch.no_grad():
        expected = scores(net(torch.from_numpy(depth)), head).numpy()
    assert np.abs(y - expected).max() <= 1e-5
    if head == "best_angle":
        assert np.allclose(y.sum(1), 1.0, atol=1e-5)
    if head == "collision_free":
        assert ((y >= 0) & (y <= 1)).all()


def test_torchscript_file_runs_with_torch_alone_and_checks_its_input(compact_runs):
    out = compact_runs.model("collision_free")  # runs["collision_free"] exported to TorchScript
    code = f"""
import sys, warnings, torch
warnings.simplefilter("ignore", FutureWarning)
extra = {{"depthnav.json": ""}}
m = torch.jit.load(r"{out}", _extra_files=extra)
x = torch.full((2, 1, 120, 140), float("nan"))
print(tuple(m(x).shape), "depthnav" in sys.modules)
for bad in (torch.zeros(2, 100, 140), torch.zeros(2, 120, 140, dtype=torch.float64), torch.zeros(2, 3, 120, 140)):
    try:
        m(bad)
    except Exception as exc:
        print("error:", str(exc).strip().splitlines()[-1])
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "(2, 51) False"
    assert len(lines) == 4 and all("(B, 120, 140) or (B, 1, 120, 140)" in line for line in lines[1:])


def test_goal_rules():
    angles = np.linspace(-0.4, 0.4, 51)
    conf = np.linspace(1.0, 0.0, 51)  # most confident on the right (negative angles)
    goal = (8.0, 8.0 * np.tan(0.195))
    chosen = to_goal_angles(conf, angles, goal, 5)
    assert chosen[:5] == [0, 1, 2, 3, 4] and angles[chosen[5]] == pytest.approx(0.192)
    biased = gaussian_goal_bias(conf, angles, goal, sigma=0.05)
    assert abs(angles[int(np.argmax(biased))] - 0.195) < 0.05  # pulled towards the goal
    assert np.all(gaussian_goal_bias(conf, angles, goal, sigma=1e3) == pytest.approx(conf))


def test_predict_reads_every_input_type(tmp_path, runs, tiny_val, compact_runs):
    from PIL import Image

    model = tmp_path / "m.pt"
    shutil.copy(compact_runs.model("collision_free"), model)  # runs["collision_free"] exported to TorchScript
    with h5py.File(tiny_val, "r") as f:
        depth = f["depth"][4]
    npy, png = tmp_path / "d.npy", tmp_path / "d.png"
    np.save(npy, depth)
    mm = np.where(np.isnan(depth), 0, np.round(depth * 1000)).astype(np.uint16)
    Image.fromarray(mm).save(png)
    a = predict(model, f"{tiny_val}:4")[0]
    b = predict(model, str(npy))[0]
    c = predict(model, str(png))[0]
    assert np.array_equal(a.confidence, b.confidence)
    assert np.allclose(a.confidence, c.confidence, atol=1e-3)  # millimetre rounding
    assert np.array_equal(read_depth(str(png))[np.isnan(depth)], np.full(np.isnan(depth).sum(), np.nan),
                          equal_nan=True)
    out = tmp_path / "rays.png"
    proc = cli("predict", f"{tiny_val}:4", "--model", str(model), "--goal", "6,-1", "--top-k", "3",
               "--png", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "top 3 angles by P(collision-free)" in proc.stdout
    assert "to-goal candidates" in proc.stdout and "Gaussian goal bias" in proc.stdout
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 20000
    behind = cli("predict", f"{tiny_val}:4", "--model", str(model), "--goal", "-5,0")
    assert behind.returncode == 0, behind.stderr
    warned = [line for line in behind.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warned) == 1 and "more than 3 sigma" in warned[0]
    blank = tmp_path / "blank.h5"
    shutil.copy(tiny_val, blank)
    with h5py.File(blank, "r+") as f:
        f["depth"][...] = np.nan
    proc = cli("export", "--checkpoint", str(runs["collision_free"]), "--out", str(tmp_path / "b.pt"),
               "--data", str(blank))
    assert proc.returncode == 0, proc.stderr
    assert "almost all no-return" in proc.stderr


def test_bad_export_and_predict_input(tmp_path, runs, tiny_val, compact_runs):
    from PIL import Image

    model = tmp_path / "m.pt"
    shutil.copy(compact_runs.model("best_angle"), model)  # runs["best_angle"] exported to TorchScript
    foreign_ckpt = tmp_path / "x.pt"
    torch.save({"weights": torch.zeros(1)}, foreign_ckpt)
    assert_one_line_error(cli("export", "--checkpoint", str(foreign_ckpt), "--out", str(tmp_path / "y.pt")),
              "not a depthnav checkpoint")
    assert_one_line_error(cli("export", "--checkpoint", str(runs["best_angle"]), "--out", str(model)), "already exists")
    assert_one_line_error(cli("export", "--checkpoint", str(runs["best_angle"]), "--out", str(tmp_path / "no" / "m.pt")),
              "does not exist")
    assert_one_line_error(cli("export", "--checkpoint", str(runs["best_angle"]), "--out", str(tmp_path / "m.onnx"),
                      "--format", "tflite"), "unknown --format")
    not_model = tmp_path / "not_model.pt"
    not_model.write_bytes(b"hello")
    assert_one_line_error(cli("predict", f"{tiny_val}:0", "--model", str(not_model)), "not a depthnav model file")
    scripted = tmp_path / "plain.pt"
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(scripted))
    assert_one_line_error(cli("predict", f"{tiny_val}:0", "--model", str(scripted)), "not a depthnav model file")
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((100, 140), np.float32))
    assert_one_line_error(cli("predict", str(wrong), "--model", str(model)), "is 140x100 but the model takes 140x120")
    ints = tmp_path / "ints.npy"
    np.save(ints, np.zeros((120, 140), np.int32))
    assert_one_line_error(cli("predict", str(ints), "--model", str(model)), "must be float depth in metres")
    eight = tmp_path / "eight.png"
    Image.fromarray(np.zeros((120, 140), np.uint8)).save(eight)
    assert_one_line_error(cli("predict", str(eight), "--model", str(model)), "not 16-bit")
    assert_one_line_error(cli("predict", f"{tiny_val}:999", "--model", str(model)), "index 999 is out of range")
    assert_one_line_error(cli("predict", f"{tiny_val}:0", "--model", str(model), "--png", str(tmp_path / "no" / "x.png")),
              "does not exist")


def test_missing_onnx_packages_are_named(tmp_path, runs, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if it were not installed
    proc = cli("export", "--checkpoint", str(runs["collision_free"]), "--out", str(tmp_path / "m.onnx"),
               "--format", "onnx")
    assert_one_line_error(proc, "needs onnxruntime")
    assert not (tmp_path / "m.onnx").exists()


def test_export_benchmark_measures_three_variants(monkeypatch):
    """Three different callables (the eager model, the TorchScript file loaded back, the
    torch.export file loaded back) that compute the same function, each timed at batch 1 and at
    the batch asked for; the rows are those timings."""
    from depthnav.deploy import bench_export
    from depthnav.deploy.bench_export import format_report, run_benchmark

    timed, median_seconds = [], bench_export.median_seconds

    def recorded(fn, arg, repeats):
        seconds = median_seconds(fn, arg, repeats)
        timed.append((fn, arg, repeats, seconds))
        return seconds

    monkeypatch.setattr(bench_export, "median_seconds", recorded)
    bench = run_benchmark("compact", repeats=3, batch=8)
    names = ["eager", "torchscript file", "torch.export file"]
    assert list(bench.rows) == names and len(timed) == 6
    fns = [timed[2 * i][0] for i in range(3)]
    assert len({id(fn) for fn in fns}) == 3 and all(timed[2 * i + 1][0] is fns[i] for i in range(3))
    assert isinstance(fns[1], torch.jit.ScriptModule) and not isinstance(fns[2], torch.jit.ScriptModule)
    one, many = timed[0][1], timed[1][1]
    assert one.shape == (1, 120, 140) and many.shape == (8, 120, 140)
    assert [(arg is one, repeats) for _, arg, repeats, _ in timed[::2]] == [(True, 3)] * 3
    assert [(arg is many, repeats) for _, arg, repeats, _ in timed[1::2]] == [(True, 3)] * 3
    with torch.no_grad():
        outputs = [fn(many) for fn in fns]
    assert all(torch.allclose(out, outputs[0], atol=1e-5) for out in outputs[1:])  # the same model
    for i, name in enumerate(names):
        assert bench.rows[name] == (timed[2 * i][3] * 1000.0, 8 / timed[2 * i + 1][3])
    text = format_report(bench)
    for name, (latency, throughput) in bench.rows.items():
        assert f"  {name:<20}{latency:>12.2f}{throughput:>16.1f}" in text.splitlines()
    worst = max(latency for latency, _ in bench.rows.values()) / bench.rows["eager"][0]
    assert bench.targets()[0].value == worst
