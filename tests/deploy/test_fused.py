"""The fused inference graph (deploy/fused.py), the ONNX Runtime path navigate loads, and the
compact_small architecture: each compared with the unfused model or with torch's own layers."""

import csv
import json
import subprocess
import sys

import h5py
import numpy as np
import onnx
import pytest
import torch
from torch import nn

from conftest import cli, train_config
from depthnav.config import GenerateConfig
from depthnav.deploy.bench_export import format_latency_table, latency_table
from depthnav.deploy.export import export
from depthnav.deploy.fused import FusedNet, fold_batch_norm, fused_pool, uniform_pool
from depthnav.deploy.modelfile import load_model, onnx_session_options
from depthnav.deploy.wrapper import DeployedModel
from depthnav.learn.checkpoint import load_checkpoint, model_from_checkpoint, untrained_model
from depthnav.learn.model import scores

HEADS = ["collision_free", "best_angle", "regression"]


def depth_batch(n: int, seed: int = 0) -> torch.Tensor:
    """(n, 120, 140) metres with NaN, +inf and -inf pixels, as a sensor may give them."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.4, 5.0, (n, 120, 140)).astype(np.float32)
    x[rng.random(x.shape) < 0.1] = np.nan
    x[rng.random(x.shape) < 0.01] = np.inf
    x[rng.random(x.shape) < 0.01] = -np.inf
    return torch.from_numpy(x)


def with_random_batch_norm(net: nn.Module, seed: int = 0) -> nn.Module:
    """Give every batch norm non-trivial statistics and affine terms, so folding them matters."""
    g = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            n = m.num_features
            m.running_mean.copy_(torch.rand(n, generator=g) - 0.5)
            m.running_var.copy_(torch.rand(n, generator=g) * 2 + 0.2)
            m.weight.data.copy_(torch.rand(n, generator=g) + 0.5)
            m.bias.data.copy_(torch.rand(n, generator=g) - 0.5)
    return net.eval()


@pytest.mark.parametrize("size, out", [(9, 8), (8, 2), (8, 8), (12, 4), (10, 4), (7, 3), (5, 1), (9, 2)])
def test_fused_pool_equals_adaptive_pooling(size, out):
    x = torch.randn(2, 3, size, size + 1)
    expected = nn.AdaptiveAvgPool2d((out, out))(x)
    pool = fused_pool((size, size + 1), (out, out))
    assert torch.allclose(pool(x), expected, atol=1e-6)
    windows = uniform_pool(size, out)
    if windows is not None:  # the plain pool's windows, checked by hand: kernel k at stride s
        k, s = windows
        by_hand = torch.stack([x[:, :, i * s:i * s + k].mean(2) for i in range(out)], 2)
        assert torch.allclose(by_hand, nn.AdaptiveAvgPool2d((out, size + 1))(x), atol=1e-6)


def test_the_compact_grid_becomes_a_plain_average_pool():
    assert uniform_pool(9, 8) == (2, 1) and uniform_pool(8, 2) == (4, 4)
    assert uniform_pool(10, 4) is None  # windows [0,3) [2,5) [5,8) [7,10): not evenly spaced
    assert isinstance(fused_pool((8, 9), (2, 8)), nn.AvgPool2d)
    assert isinstance(fused_pool((10, 9), (4, 8)), nn.AdaptiveAvgPool2d)


def test_folded_batch_norm_equals_convolution_then_batch_norm():
    conv = nn.Conv2d(4, 6, 3, stride=2, padding=1, bias=False)
    bn = with_random_batch_norm(nn.BatchNorm2d(6))
    x = torch.randn(3, 4, 15, 18)
    with torch.no_grad():
        assert torch.allclose(fold_batch_norm(conv, bn)(x), bn(conv(x)), atol=1e-5)


@pytest.mark.parametrize("arch", ["compact", "compact_small"])
@pytest.mark.parametrize("head", HEADS)
def test_fused_net_equals_the_deployed_model(arch, head):
    torch.manual_seed(1)
    net = with_random_batch_norm(untrained_model(arch, head, GenerateConfig()))
    x = depth_batch(6)
    with torch.no_grad():
        expected = DeployedModel(net)(x)
        fused = FusedNet(net)(x)
    assert fused.shape == expected.shape == ((6,) if head == "regression" else (6, 51))
    assert (fused - expected).abs().max() <= 1e-5
    if head == "collision_free":  # p(free), not p(blocked): the two differ unless every p is 1/2
        assert (expected - 0.5).abs().max() > 1e-3


def test_compact_small_has_half_the_channels_and_the_compact_keys():
    compact = untrained_model("compact", "collision_free", GenerateConfig())
    small = untrained_model("compact_small", "collision_free", GenerateConfig())
    assert compact.backbone.out_features == 2048 and small.backbone.out_features == 1024
    assert [m.out_channels for m in small.backbone.modules() if isinstance(m, nn.Conv2d)] == [16, 32, 64]
    assert list(compact.state_dict()) == list(small.state_dict())  # same layout; old checkpoints load


def run_in_fresh_process(path, images: np.ndarray, tmp_path) -> np.ndarray:
    """``load_model(path, threads=1).run(images)`` in a new interpreter."""
    np.save(tmp_path / "x.npy", images)
    code = ("import sys, numpy as np\nfrom pathlib import Path\nfrom depthnav.deploy.modelfile import load_model\n"
            "m = load_model(Path(sys.argv[1]), 1)\nm.warm_up()\n"
            "np.save(sys.argv[3], m.run(np.load(sys.argv[2])))\nprint('torch' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path), str(tmp_path / "x.npy"), str(tmp_path / "y.npy")],
                          capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "False"  # ONNX Runtime alone ran the model
    return np.load(tmp_path / "y.npy")


def test_onnx_export_is_fused_and_agrees_with_the_eager_model_in_a_fresh_process(tmp_path, compact_runs, tiny_val):
    ckpt = compact_runs.checkpoint("collision_free")
    out = tmp_path / "m.onnx"
    export(ckpt, out, "onnx")
    ops = [node.op_type for node in onnx.load(str(out)).graph.node]
    assert "Conv" in ops and not {"BatchNormalization", "GatherND", "Softmax", "IsNaN"} & set(ops)
    assert len(ops) <= 20
    with h5py.File(tiny_val, "r") as f:
        depth = f["depth"][8:16]  # beyond the 8 images the exporter verified with
    net = model_from_checkpoint(load_checkpoint(ckpt))
    with torch.no_grad():
        expected = scores(net(torch.from_numpy(depth)), "collision_free").numpy()
    got = run_in_fresh_process(out, depth, tmp_path)
    assert got.shape == (8, 51) and np.abs(got - expected).max() <= 1e-5
    assert json.loads(onnx.load(str(out)).metadata_props[0].value)["arch"] == "compact"


def test_navigate_drives_an_onnx_model_file_on_the_threads_it_was_given(tmp_path, compact_runs):
    """The fast path end to end: an exported .onnx file drives the learned planner through the
    CLI, and the episode rows record ONNX Runtime's one intra-op thread (torch's count is not it)."""
    out = tmp_path / "m.onnx"
    export(compact_runs.checkpoint("collision_free"), out, "onnx")
    proc = cli("navigate", "--model", str(out), "--planners", "learned_to_goal", "--knowledge", "perception",
               "--barrels", "3", "--scenes", "2", "--workers", "2", "--out", str(tmp_path / "nav"))
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "nav" / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and {r["planner"] for r in rows} == {"learned_to_goal"}
    assert {r["inference_threads"] for r in rows} == {"1"}  # in both spawned workers
    assert all(int(r["replannings"]) > 0 and float(r["inference_ms_per_replanning"]) > 0 for r in rows)


def test_compact_small_trains_exports_and_keeps_parity(tmp_path, tiny_dataset, tiny_val):
    from depthnav.learn.train import train

    train(train_config(head="collision_free", arch="compact_small", epochs=1), tiny_dataset, tiny_val,
          tmp_path / "run", progress=False)
    ckpt = tmp_path / "run" / "best.pt"
    with h5py.File(tiny_val, "r") as f:
        depth = f["depth"][:8]
    net = model_from_checkpoint(load_checkpoint(ckpt))
    with torch.no_grad():
        expected = scores(net(torch.from_numpy(depth)), "collision_free").numpy()
    for suffix, fmt in ((".pt", "torchscript"), (".onnx", "onnx")):
        export(ckpt, tmp_path / f"m{suffix}", fmt)
        model = load_model(tmp_path / f"m{suffix}", 1)
        assert model.meta["arch"] == "compact_small" and model.threads == 1
        assert np.abs(model.run(depth) - expected).max() <= 1e-5


def test_onnx_sessions_run_sequentially_on_the_threads_asked_for():
    options = onnx_session_options(1)
    import onnxruntime as ort

    assert options.intra_op_num_threads == 1 and options.inter_op_num_threads == 1
    assert options.execution_mode == ort.ExecutionMode.ORT_SEQUENTIAL
    assert options.graph_optimization_level == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    assert onnx_session_options(None).intra_op_num_threads == 0  # ONNX Runtime's "one per core"


def test_latency_table_times_every_runtime_of_every_arch():
    before = torch.get_num_threads()
    table = latency_table(("compact_small",), calls=6, rounds=2)
    assert torch.get_num_threads() == before  # loading with threads=1 is undone afterwards
    runtimes = ["eager", "torchscript file", "onnx file (ORT)"]
    assert list(table.rows) == [(r, "compact_small") for r in runtimes]
    assert all(0 < p50 <= p90 for p50, p90 in table.rows.values())
    [target] = table.targets()
    assert target.value == min(p50 for p50, _ in table.rows.values())
    text = format_latency_table(table).splitlines()
    assert text[0].startswith("batch-1 latency, CPU, 1 thread(s), 6 calls each")
    assert sum(line.strip().startswith(tuple(runtimes)) for line in text) == 3
