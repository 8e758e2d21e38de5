"""Several training files mixed by weights, several held-out files, and versions 1 and 2 together:
real files from `depthnav generate` at tiny sizes, real training steps."""

import dataclasses
import json
import shutil

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from conftest import TINY, assert_one_line_error, cli, tiny_config, train_config
from depthnav import dataset as schema
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import load_checkpoint
from depthnav.learn.data import DepthDataset, check_compatible, read_meta
from depthnav.learn.distributed import Ranks
from depthnav.learn.loop import epoch_loader
from depthnav.learn.mixture import MixedDataset, Mixture, MixtureBatches, merged_stats
from depthnav.learn.train import train
from depthnav.rng import epoch_seed

TRAIN_TINY = TINY.parent / "train_tiny.yaml"


@pytest.fixture(scope="module")
def second(tmp_path_factory):
    """A second 20-sample training file (seed 1) and a 12-sample held-out file of seed 1."""
    root = tmp_path_factory.mktemp("second")
    generate(tiny_config(samples=20, seed=1), root / "b.h5", workers=1, progress=False)
    generate(tiny_config(samples=12, seed=1, split="test"), root / "b_test.h5", workers=1, progress=False)
    return root / "b.h5", root / "b_test.h5"


def _train_cli(data, val, out, *extra):
    args = [a for d in data for a in ("--data", str(d))] + [a for v in val for a in ("--val", str(v))]
    return cli("train", "--config", str(TRAIN_TINY), *args, "--out", str(out), "--arch", "compact", *extra)


def _depth(path):
    with h5py.File(path, "r") as f:
        return f["depth"][:].astype(np.float64)


def _numpy_stats(paths):
    """numpy's per-pixel stats of every image of ``paths`` together: (valid fraction (H, W), the
    pixels ever valid, mean and population std of the valid values at those pixels)."""
    images = np.concatenate([_depth(p) for p in paths])
    valid = ~np.isnan(images)
    seen = valid.any(axis=0)
    values = images[:, seen]
    return valid.mean(axis=0), seen, np.nanmean(values, axis=0), np.nanstd(values, axis=0)


@pytest.mark.parametrize("option", ["--data-weights", "--weights"])  # the spelling: numbers, not AlexNet's
def test_two_weighted_files_train_and_both_are_recorded(tmp_path, tiny_dataset, tiny_val, second, option):
    out = tmp_path / "run"
    proc = _train_cli([tiny_dataset, second[0]], [tiny_val], out, option, "1,0.5", "--epochs", "1")
    assert proc.returncode == 0, proc.stderr
    ckpt = load_checkpoint(out / "best.pt")
    assert [(d["path"], d["seed"], d["split"], d["n_samples"], d["weight"]) for d in ckpt["datasets"]] == [
        (str(tiny_dataset), 0, "train", 30, 1.0), (str(second[0]), 1, "train", 20, 0.5)]
    assert ckpt["dataset"] == {k: v for k, v in ckpt["datasets"][0].items() if k != "weight"}
    # The normalisation baked into the model is that of every training image together (numpy over
    # the concatenated images, population std over the valid values of each pixel).
    valid_fraction, seen, mean, std = _numpy_stats([tiny_dataset, second[0]])
    stats = ckpt["stats"]
    np.testing.assert_allclose(stats["valid_fraction"].numpy(), valid_fraction, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stats["mean"].numpy()[seen], mean, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(stats["std"].numpy()[seen], std, rtol=1e-7, atol=1e-9)
    # The prior is that of every training sample's labels.
    with h5py.File(tiny_dataset, "r") as a, h5py.File(second[0], "r") as b:
        free = np.concatenate([a["labels/perception/distance"][:], b["labels/perception/distance"][:]]) >= 4.0
    np.testing.assert_allclose(ckpt["prior"]["p_free"], free.mean(axis=0))
    # An epoch holds 30 + round(0.5 x 20) = 40 samples: 3 batches of 16.
    assert ckpt["schedule"]["step"] == 3


def test_merged_stats_equal_the_concatenations(tiny_dataset, second):
    metas = [read_meta(tiny_dataset, "perception"), read_meta(second[0], "perception")]
    merged = merged_stats(metas)
    valid_fraction, seen, mean, std = _numpy_stats([tiny_dataset, second[0]])
    assert merged.n_images == 50 and np.array_equal(merged.count, np.rint(valid_fraction * 50))
    np.testing.assert_allclose(merged.mean[seen], mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(merged.std[seen], std, rtol=1e-7, atol=1e-9)
    assert not merged.count[~seen].any() and not merged.mean[~seen].any()


@pytest.mark.parametrize("weights, pattern", [
    ("1", "gives 1 weights for 2 --data files"),
    ("1,0.5,2", "gives 3 weights for 2 --data files"),
    ("1,-0.5", "--data-weights -0.5 must be a number in [0, 1000]"),
    ("0,0", "are all 0"),
    ("1,nan", "--data-weights nan must be a number"),
    ("1,x", "must be comma-separated numbers"),
    ("", "--data-weights is empty"),  # an unset shell variable: not silently every weight 1
    (" ", "--data-weights is empty"),
])
def test_bad_weights_are_refused_in_one_line(tmp_path, tiny_dataset, tiny_val, second, weights, pattern):
    out = tmp_path / "run"
    assert_one_line_error(_train_cli([tiny_dataset, second[0]], [tiny_val], out, "--data-weights", weights), pattern)
    assert not out.exists()


def test_files_that_cannot_be_mixed_are_refused(tmp_path, tiny_dataset, tiny_val, second):
    wide = tmp_path / "wide.h5"
    generate(tiny_config(samples=4, seed=2, robot__radius=0.25), wide, progress=False)
    proc = _train_cli([tiny_dataset, wide], [tiny_val], tmp_path / "r1")
    assert_one_line_error(proc, f"{tiny_dataset} and {wide} were generated for different embodiments")
    assert "robot.radius 0.178 vs 0.25" in proc.stderr
    assert_one_line_error(_train_cli([tiny_dataset, tiny_dataset], [tiny_val], tmp_path / "r2"), "is given twice")
    # A held-out file may not share the scenes of any training file, but two held-out files may share theirs.
    assert_one_line_error(_train_cli([tiny_dataset, second[0]], [tiny_val, second[0]], tmp_path / "r3"),
                          f"{second[0]} has the same scenes as {second[0]}")
    assert not any((tmp_path / f"r{i}").exists() for i in (1, 2, 3))


def test_a_copy_of_a_training_file_is_not_a_second_file(tmp_path, tiny_dataset, tiny_val):
    """The same scenes under another path (a copy; the same seed and split) are refused as the
    same path given twice is, before anything is written."""
    copy = tmp_path / "copy.h5"
    shutil.copy(tiny_dataset, copy)
    out = tmp_path / "run"
    assert_one_line_error(_train_cli([tiny_dataset, copy], [tiny_val], out),
                          f"--data {copy} has the same scenes as --data {tiny_dataset} (seed 0, split train)")
    assert not out.exists()


def test_every_held_out_file_is_validated_every_epoch(tmp_path, tiny_dataset, tiny_val, second):
    twin = tmp_path / "twin_test.h5"
    shutil.copy(second[1], twin)  # the same seed and split as second[1]: allowed between held-out files
    out = tmp_path / "run"
    proc = _train_cli([tiny_dataset], [tiny_val, second[1], twin], out, "--epochs", "1")
    assert proc.returncode == 0, proc.stderr
    record = load_checkpoint(out / "last.pt")["metrics"]
    by_file = record["val_by_file"]
    assert list(by_file) == [str(tiny_val), str(second[1]), str(twin)]
    same = lambda a, b: json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN equal to NaN
    assert record["val_loss"] == by_file[str(tiny_val)]["val_loss"] and same(record["metrics"], by_file[str(tiny_val)]["metrics"])
    assert same(by_file[str(second[1])], by_file[str(twin)])  # the same images
    assert by_file[str(tiny_val)]["val_loss"] != by_file[str(second[1])]["val_loss"]
    for path, entry in by_file.items():
        line = next(text for text in proc.stdout.splitlines() if text.strip().startswith(f"{path}:"))
        assert f"top5_precision {entry['metrics']['top5_precision']:.4f}" in line
        assert f"roc_auc {entry['metrics']['roc_auc']:.4f}" in line
    assert [d["path"] for d in load_checkpoint(out / "last.pt")["val_datasets"]] == list(by_file)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = min((out / "tb").rglob("events.out.tfevents.*"), key=lambda p: len(str(p)))
    tags = set(EventAccumulator(str(events.parent)).Reload().Tags()["scalars"])
    assert {"val/loss", "val/roc_auc", "val_by_file/tiny_val/loss", "val_by_file/b_test/roc_auc",
            "val_by_file/twin_test/top5_precision"} <= tags


def test_one_file_trains_in_todays_order(tiny_dataset):
    """Weight 1 everywhere: the batches of torch's own shuffling loader, seeded by (seed, epoch)."""
    targets = np.arange(30)
    dataset = DepthDataset(tiny_dataset, targets, in_memory=True)
    cfg = train_config(batch_size=8, seed=5)
    for epoch in (0, 3):
        ours = [y.tolist() for _, y in epoch_loader(dataset, cfg, epoch, Ranks(), Mixture((30,), (1.0,)))]
        reference = DataLoader(range(30), batch_size=8, shuffle=True,
                               generator=torch.Generator().manual_seed(epoch_seed(5, epoch)))
        assert ours == [b.tolist() for b in reference]


def test_a_weighted_epoch_draws_each_files_share():
    mixture = Mixture((10, 20, 5), (2.0, 0.5, 0.0))
    order = mixture.order(11).numpy()
    assert len(order) == mixture.epoch_samples == 30
    counts = np.bincount(order, minlength=35)
    assert (counts[:10] == 2).all()  # weight 2: every sample twice
    assert (counts[10:30] <= 1).all() and counts[10:30].sum() == 10  # weight 0.5: half, none repeated
    assert counts[30:].sum() == 0  # weight 0: not drawn
    assert np.array_equal(order, mixture.order(11).numpy())
    assert not np.array_equal(order, mixture.order(12).numpy())
    assert set(np.flatnonzero(counts[10:30])) != set(np.flatnonzero(np.bincount(mixture.order(12).numpy(),
                                                                             minlength=35)[10:30]))
    one = list(MixtureBatches(mixture, 8, 11, Ranks()))
    assert [i for b in one for i in b] == order.tolist() and [len(b) for b in one] == [8, 8, 8, 6]
    parts = [list(MixtureBatches(mixture, 8, 11, Ranks(r, 2))) for r in range(2)]
    assert [a + b for a, b in zip(*parts)] == one  # torchrun ranks split the one-process batches


def test_a_mixed_dataset_reads_each_files_samples(tiny_dataset, second):
    a = DepthDataset(tiny_dataset, np.arange(30), in_memory=True)
    b = DepthDataset(second[0], np.arange(100, 120), in_memory=False)
    mixed = MixedDataset([a, b])
    x, y = mixed.__getitems__([31, 2, 49, 2])
    assert y.tolist() == [101, 2, 119, 2] and not mixed.in_memory
    for got, (part, i) in zip(x, [(b, 1), (a, 2), (b, 19), (a, 2)]):
        assert torch.equal(got.nan_to_num(-1), part.clean([i])[0][0].nan_to_num(-1))


def test_a_weighted_resumed_run_equals_the_uninterrupted_one(tmp_path, tiny_dataset, tiny_val, second):
    data, weights = [tiny_dataset, second[0]], [0.5, 1.5]
    straight, split = tmp_path / "straight", tmp_path / "split"
    train(train_config(arch="compact", epochs=3), data, tiny_val, straight, progress=False, weights=weights)
    train(train_config(arch="compact", epochs=1), data, tiny_val, split, progress=False, weights=weights)
    train(train_config(arch="compact", epochs=3), data, tiny_val, split, resume=True, progress=False, weights=weights)
    a, b = load_checkpoint(straight / "last.pt")["model"], load_checkpoint(split / "last.pt")["model"]
    assert all(torch.equal(a[key], b[key]) for key in a)
    with pytest.raises(DepthnavError, match=r"trained on 2 --data files .*not 1; resume with the same --data list"):
        train(train_config(arch="compact", epochs=4), [tiny_dataset], tiny_val, split, resume=True, progress=False)
    with pytest.raises(DepthnavError, match=rf"weighted --data {second[0]} by 1.5, not 2"):
        train(train_config(arch="compact", epochs=4), data, tiny_val, split, resume=True, progress=False,
              weights=[0.5, 2.0])
    with pytest.raises(DepthnavError, match="resume with the same --val list"):  # best.pt compares their losses
        train(train_config(arch="compact", epochs=4), data, second[1], split, resume=True, progress=False,
              weights=weights)


def test_the_few_steps_warning(tmp_path, tiny_dataset, tiny_val):
    # 30 samples in batches of 16: 2 steps an epoch, 2 in all with --epochs 1.
    few = _train_cli([tiny_dataset], [tiny_val], tmp_path / "few", "--epochs", "1", "--set", "few_steps_warning=3")
    assert few.returncode == 0, few.stderr
    warnings = [line for line in few.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1, few.stderr
    assert "takes 2 optimiser steps in all (1 epochs x 2 batches of 16 from 30 samples)" in warnings[0]
    assert "fewer than the 3" in warnings[0] and "lower --batch-size or raise --epochs" in warnings[0]
    enough = _train_cli([tiny_dataset], [tiny_val], tmp_path / "enough", "--epochs", "1",
                        "--set", "few_steps_warning=2")
    assert enough.returncode == 0 and "warning: " not in enough.stderr, enough.stderr


def test_schema_versions_one_and_two_train_and_evaluate_together(tmp_path, tiny_dataset, tiny_val, second):
    a, b = read_meta(tiny_dataset, "perception"), read_meta(tiny_val, "perception")
    assert check_compatible(a, dataclasses.replace(b, schema_version=2)) == []
    with pytest.raises(DepthnavError, match="schema versions differ"):
        check_compatible(a, dataclasses.replace(b, schema_version=7))
    if 2 not in getattr(schema, "READABLE_VERSIONS", ()):
        pytest.skip("this depthnav does not read schema version 2 files yet")
    v2 = tmp_path / "v2_test.h5"  # a held-out file in version 2's layout: version 1's arrays plus state/...
    shutil.copy(second[1], v2)
    with h5py.File(v2, "a") as f:
        f.attrs["schema_version"] = 2
        for key, (columns, dtype) in schema.STATE_KEYS.items():
            f.create_dataset(key, data=np.zeros((12, columns), dtype=dtype))
    out = tmp_path / "run"
    proc = _train_cli([tiny_dataset], [tiny_val, v2], out, "--epochs", "1")
    assert proc.returncode == 0, proc.stderr
    assert str(v2) in load_checkpoint(out / "best.pt")["metrics"]["val_by_file"]
    evaluated = cli("evaluate", "--checkpoint", str(out / "best.pt"), "--data", str(v2))
    assert evaluated.returncode == 0 and "roc_auc" in evaluated.stdout, evaluated.stderr


def test_another_angle_grid_and_a_malformed_weights_list_are_refused(tmp_path, tiny_dataset, tiny_val, second):
    other = tmp_path / "angles31.h5"
    generate(tiny_config(samples=12, seed=2, split="test", trajectory__n_angles=31), other, workers=1,
             progress=False)
    assert_one_line_error(_train_cli([tiny_dataset], [other], tmp_path / "a"), "use different angle grids")
    # `--weights` given a list is read as mixture weights, so a malformed one is refused, not ignored
    assert_one_line_error(_train_cli([tiny_dataset, second[0]], [tiny_val], tmp_path / "b", "--weights", "1,,0.5"),
                          "comma-separated numbers")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
