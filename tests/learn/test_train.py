import json

import h5py
import numpy as np
import pytest
import torch

from conftest import TINY, cli, train_config
from depthnav.learn.checkpoint import build_model, load_checkpoint, model_from_checkpoint
from depthnav.learn.data import DepthDataset, read_meta, targets_for
from depthnav.learn.head_metrics import head_metrics
from depthnav.learn.model import loss_fn, scores
from depthnav.learn.train import train

TRAIN_TINY = TINY.parent / "train_tiny.yaml"


@pytest.mark.parametrize("head", ["regression", "best_angle", "collision_free"])
def test_every_head_trains_checkpoints_and_logs(tmp_path, tiny_dataset, tiny_val, head):
    out = tmp_path / "run"
    cfg = train_config(head=head, arch="compact")
    result = train(cfg, tiny_dataset, tiny_val, out, progress=False)
    assert result.epochs_run == 2 and len(result.history) == 2
    record = result.history[-1]
    assert np.isfinite(record["train_loss"]) and np.isfinite(record["val_loss"])
    assert record["samples_per_s"] > 0
    key = {"regression": "mae", "best_angle": "top5_accuracy", "collision_free": "top5_precision"}[head]
    assert key in record["metrics"]
    ckpt = load_checkpoint(out / "last.pt")
    assert ckpt["head"] == head and ckpt["epoch"] == 1 and ckpt["labels"] == "perception"
    assert ckpt["angles"].shape == (51,) and ckpt["stats"]["mean"].shape == (120, 140)
    assert {"git_commit", "torch"} <= ckpt["provenance"].keys()
    assert (out / "best.pt").is_file()
    events = list((out / "tb").rglob("events.out.tfevents.*"))
    assert events
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(min(events, key=lambda p: len(str(p))).parent)).Reload()
    tags = acc.Tags()
    assert {"train/loss", "val/loss", "train/lr", "perf/train_samples_per_s", f"val/{key}"} <= set(tags["scalars"])
    assert "images/val_true_top_pred_bottom" in tags["images"]
    # The checkpoint alone rebuilds the model, and it predicts what training measured: its loss and
    # metrics on the whole held-out file, computed here, are the last epoch's record.
    model = model_from_checkpoint(ckpt).eval()
    val_meta = read_meta(tiny_val, "perception")
    x, y = DepthDataset(tiny_val, targets_for(val_meta, head, cfg.tie_tolerance)).__getitems__(list(range(20)))
    with torch.no_grad():
        logits = model(x)
    assert float(loss_fn(logits, y, head)) == pytest.approx(record["val_loss"], rel=1e-5)
    measured = head_metrics(head, scores(logits, head).numpy(), val_meta.distance, val_meta.angles,
                            val_meta.threshold, cfg.tie_tolerance)
    _assert_close(measured, record["metrics"])
    # It trained: on the training images its loss is well below that of the same network as
    # initialised (the run's seed rebuilds the starting weights).
    train_meta = read_meta(tiny_dataset, "perception")
    x, y = DepthDataset(tiny_dataset, targets_for(train_meta, head, cfg.tie_tolerance)).__getitems__(list(range(30)))
    torch.manual_seed(cfg.seed)
    start = build_model(cfg, train_meta.mean, train_meta.std, train_meta.valid_fraction, len(train_meta.angles),
                        None).eval()
    with torch.no_grad():
        before, after = float(loss_fn(start(x), y, head)), float(loss_fn(model(x), y, head))
    assert np.isfinite(after) and after < 0.9 * before, (before, after)


def _assert_close(got, want, where="metrics"):
    """Nested dicts and lists of numbers equal to float rounding (NaN equal to NaN)."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        for key in want:
            _assert_close(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, (list, tuple)):
        assert isinstance(got, (list, tuple)) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_close(g, w, f"{where}[{i}]")
    elif isinstance(want, (int, float)) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=1e-5, abs=1e-6, nan_ok=True), where
    else:
        assert got == want, where


def _weights(path):
    return load_checkpoint(path)["model"]


@pytest.mark.parametrize("arch, extra", [("compact", {}), ("alexnet", {"freeze_backbone": "true"})])
def test_resumed_training_equals_uninterrupted(tmp_path, tiny_dataset, tiny_val, imagenet_home, arch, extra):
    straight = tmp_path / "straight"
    train(train_config(arch=arch, epochs=3, **extra), tiny_dataset, tiny_val, straight, progress=False)
    split = tmp_path / "split"
    train(train_config(arch=arch, epochs=1, **extra), tiny_dataset, tiny_val, split, progress=False)
    result = train(train_config(arch=arch, epochs=3, **extra), tiny_dataset, tiny_val, split, resume=True,
                   progress=False)
    assert result.epochs_run == 2
    a, b = _weights(straight / "last.pt"), _weights(split / "last.pt")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_full_fine_tuning_of_imagenet_alexnet_runs(tmp_path, tiny_dataset, tiny_val, imagenet_home):
    out = tmp_path / "full"
    cfg = train_config(epochs=1, batch_size=15)
    before = torch.load(imagenet_home / "hub" / "checkpoints" / "alexnet-owt-7be5be79.pth", weights_only=True)
    train(cfg, tiny_dataset, tiny_val, out, progress=False)
    after = load_checkpoint(out / "last.pt")["model"]
    assert not torch.equal(after["backbone.features.0.weight"], before["features.0.weight"])  # fine-tuned


def test_frozen_backbone_keeps_the_pretrained_weights(tmp_path, tiny_dataset, tiny_val, imagenet_home):
    out = tmp_path / "frozen"
    train(train_config(epochs=1, freeze_backbone="true"), tiny_dataset, tiny_val, out, progress=False)
    before = torch.load(imagenet_home / "hub" / "checkpoints" / "alexnet-owt-7be5be79.pth", weights_only=True)
    after = load_checkpoint(out / "last.pt")["model"]
    assert torch.equal(after["backbone.features.0.weight"], before["features.0.weight"])
    assert torch.equal(after["backbone.fc.4.weight"], before["classifier.4.weight"])


def test_evaluate_compares_checkpoints_with_the_baseline(tmp_path, tiny_dataset, tiny_val, imagenet_home):
    compact, alex = tmp_path / "c", tmp_path / "a"
    train(train_config(arch="compact"), tiny_dataset, tiny_val, compact, progress=False)
    train(train_config(freeze_backbone="true"), tiny_dataset, tiny_val, alex, progress=False)
    js = tmp_path / "eval.json"
    proc = cli("evaluate", "--checkpoint", str(alex / "best.pt"), "--checkpoint", str(compact / "best.pt"),
               "--data", str(tiny_val), "--json", str(js))
    assert proc.returncode == 0, proc.stderr
    for text in ("baseline (train prior)", "alexnet, collision_free", "compact, collision_free",
                 "top5_precision", "roc_auc", "latency_ms_batch1"):
        assert text in proc.stdout
    report = json.loads(js.read_text())
    base = report["columns"]["baseline (train prior)"]
    prior = np.asarray(load_checkpoint(alex / "best.pt")["prior"]["p_free"])
    # The baseline ranks angles by the training prior, the same for every image.
    with h5py.File(tiny_val, "r") as f:
        free = f["labels/perception/distance"][:] >= 4.0
    assert base["top1_precision"] == pytest.approx(free[:, int(np.argmax(prior))].mean())


def test_cli_train_end_to_end(tmp_path, tiny_dataset, tiny_val, imagenet_home):
    out = tmp_path / "cli"
    proc = cli("train", "--config", str(TRAIN_TINY), "--data", str(tiny_dataset), "--val", str(tiny_val),
               "--out", str(out), "--head", "best_angle", "--arch", "compact", "--epochs", "1",
               env={"TORCH_HOME": str(imagenet_home)})
    assert proc.returncode == 0, proc.stderr
    assert "trained 1 epochs" in proc.stdout and (out / "best.pt").is_file()


def test_train_benchmark_measures_both_paths(tiny_dataset, monkeypatch):
    """The real path feeds train's loader over the file (other images every step), the baseline
    one batch held in memory (the same every step), and the figures are the rates measured on them."""
    from depthnav.learn import bench_train
    from depthnav.learn.bench_train import format_report, run_benchmark

    measured, rate = [], bench_train._rate

    def recorded(model, batches, optimizer, forward, device, steps, warm_up=1):
        fed = []

        def tee():
            for batch in batches:
                fed.append(batch)
                yield batch
        value = rate(model, tee(), optimizer, forward, device, steps, warm_up)
        measured.append((forward, steps, fed, value))
        return value

    monkeypatch.setattr(bench_train, "_rate", recorded)
    bench = run_benchmark(tiny_dataset, arch="compact", batch_size=4, steps=2, device_name="cpu", rounds=1)
    assert [steps for _, steps, _, _ in measured] == [2, 2, 2, 20]  # warm-up, real, in memory, frozen
    _, (_, _, real, real_rate), (_, _, held, held_rate), (frozen, _, _, frozen_rate) = measured
    assert len(real) == len(held) == 3 and all(x.shape == (4, 120, 140) for x, _ in real)
    assert all(batch is held[0] for batch in held)  # one batch, held in memory
    with h5py.File(tiny_dataset, "r") as f:
        images = f["depth"][:]
    seen = [next(i for i in range(30) if np.array_equal(image, images[i], equal_nan=True))
            for x, _ in real for image in x.numpy()]  # every image of the real path is one of the file's
    assert len(set(seen)) == 12  # and none repeats: 3 batches of 4 from a shuffled pass over 30
    assert frozen.__func__ is type(frozen.__self__).from_features
    assert (bench.real_samples_per_s, bench.synthetic_samples_per_s, bench.frozen_samples_per_s) == (
        real_rate, held_rate, frozen_rate)
    assert bench.epoch_samples == 30 and bench.in_memory and bench.batch_size == 4
    report = format_report(bench)
    assert f"real data path (train's loader):  {real_rate:8.1f}" in report
    assert f"one batch held in memory:        {held_rate:8.1f}" in report
    assert f"data path cost: {100 * (1 - real_rate / held_rate):.1f} %" in report
