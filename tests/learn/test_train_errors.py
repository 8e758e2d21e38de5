"""Bad input to train and evaluate: one line, non-zero exit, no traceback."""

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import TINY, assert_one_line_error, cli, tiny_config
from depthnav.generate.stage import generate
from depthnav.learn.evaluate import column_labels

TRAIN_TINY = TINY.parent / "train_tiny.yaml"


def _train(data, val, out, *extra, env=None):
    return cli("train", "--config", str(TRAIN_TINY), "--data", str(data), "--val", str(val),
               "--out", str(out), "--arch", "compact", *extra, env=env)


@pytest.fixture()
def compact_run(tmp_path, compact_runs):
    """A finished one-epoch compact collision-free run of its own (a copy of the session's):
    what `depthnav train --config train_tiny.yaml --arch compact --epochs 1` leaves."""
    return compact_runs.copy("collision_free", tmp_path / "compact")


def test_dataset_without_the_labels_asked_for(tmp_path, tiny_dataset, tiny_val):
    copy = tmp_path / "nolabels.h5"
    shutil.copy(tiny_dataset, copy)
    with h5py.File(copy, "a") as f:
        del f["labels/world"]
    assert_one_line_error(_train(copy, tiny_val, tmp_path / "r", "--labels", "world"), "has no 'world' labels")
    assert not (tmp_path / "r").exists()


def test_unreadable_schema_version(tmp_path, tiny_dataset, tiny_val):
    """Versions 1 and 2 train together (tests/learn/test_mixture.py); one this depthnav does not
    read is refused."""
    copy = tmp_path / "v99.h5"
    shutil.copy(tiny_val, copy)
    with h5py.File(copy, "a") as f:
        f.attrs["schema_version"] = 99
    assert_one_line_error(_train(tiny_dataset, copy, tmp_path / "r"), "schema version 99")


def test_image_size_mismatch(tmp_path, tiny_dataset):
    small = tmp_path / "small.h5"
    generate(tiny_config(samples=4, split="test", camera__width=100, camera__cx=49.5), small, progress=False)
    assert_one_line_error(_train(tiny_dataset, small, tmp_path / "r"), "image sizes differ")


def test_same_scenes_for_train_and_val(tmp_path, tiny_dataset):
    assert_one_line_error(_train(tiny_dataset, tiny_dataset, tmp_path / "r"), "has the same scenes")


def test_empty_dataset(tmp_path, tiny_dataset, tiny_val):
    empty = tmp_path / "empty.h5"
    with h5py.File(tiny_dataset, "r") as src, h5py.File(empty, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        dst.attrs["n_samples"] = 0  # consistent with its arrays, so the emptiness is what is refused

        def copy_empty(name, obj):
            if isinstance(obj, h5py.Dataset):
                shape = obj.shape if name.startswith(("stats", "trajectories")) else (0, *obj.shape[1:])
                data = obj[...] if name.startswith(("stats", "trajectories")) else np.zeros(shape, obj.dtype)
                dst.create_dataset(name, data=data)
            else:
                dst.require_group(name)
            for key, value in obj.attrs.items():
                dst[name].attrs[key] = value

        src.visititems(copy_empty)
    assert_one_line_error(_train(empty, tiny_val, tmp_path / "r"), "holds no samples")


def test_existing_run_directory(tiny_dataset, tiny_val, compact_run):
    assert_one_line_error(_train(tiny_dataset, tiny_val, compact_run), "already exists; pass --resume")


def test_resume_with_another_head(tiny_dataset, tiny_val, compact_run):
    assert_one_line_error(_train(tiny_dataset, tiny_val, compact_run, "--resume", "--head", "best_angle"),
              "trained with --head collision_free")


def test_corrupt_and_foreign_checkpoints(tmp_path, tiny_val, compact_run):
    broken = tmp_path / "broken.pt"
    broken.write_bytes((compact_run / "best.pt").read_bytes()[:3000])
    assert_one_line_error(cli("evaluate", "--checkpoint", str(broken), "--data", str(tiny_val)), "corrupt or truncated")
    import torch

    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    assert_one_line_error(cli("evaluate", "--checkpoint", str(foreign), "--data", str(tiny_val)), "not a depthnav checkpoint")


def test_missing_imagenet_weights_offline(tmp_path, tiny_dataset, tiny_val):
    proc = cli("train", "--config", str(TRAIN_TINY), "--data", str(tiny_dataset), "--val", str(tiny_val),
               "--out", str(tmp_path / "r"), env={"TORCH_HOME": str(tmp_path / "empty")})
    assert_one_line_error(proc, "alexnet-owt-7be5be79.pth")
    assert "--weights none" in proc.stderr and not (tmp_path / "r").exists()


def test_nan_loss_stops_with_the_step_and_keeps_the_last_good_checkpoint(tmp_path, tiny_dataset, tiny_val,
                                                                         compact_run):
    run = tmp_path / "nan"
    shutil.copytree(compact_run, run)
    good = (run / "last.pt").read_bytes()
    proc = _train(tiny_dataset, tiny_val, run, "--resume", "--epochs", "3", "--lr", "1e30")
    assert_one_line_error(proc, "the loss became", after_progress=True)
    assert "at epoch 1 step" in proc.stderr and "last good checkpoint" in proc.stderr
    assert (run / "last.pt").read_bytes() == good


def test_evaluate_tells_apart_checkpoints_of_the_same_name(tmp_path, compact_runs):
    """Two runs' run/best.pt (as DAgger's iterations leave them) get a column each, labelled by
    as much of their paths as tells them apart."""
    paths = []
    for name in ("iter1", "iter2"):
        (tmp_path / name / "run").mkdir(parents=True)
        paths.append(shutil.copy(compact_runs.checkpoint(), tmp_path / name / "run" / "best.pt"))
    assert column_labels([Path(p) for p in paths]) == ["iter1/run/best.pt", "iter2/run/best.pt"]
    out = tmp_path / "eval.json"
    proc = cli("evaluate", "--checkpoint", paths[0], "--checkpoint", paths[1], "--data", str(compact_runs.val),
               "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    columns = list(json.loads(out.read_text())["columns"])
    assert columns == ["baseline (train prior)", "iter1/run/best.pt (compact, collision_free)",
                       "iter2/run/best.pt (compact, collision_free)"]
