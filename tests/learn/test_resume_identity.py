"""`train --resume` goes on with what the run was trained with, or refuses with one line naming
the file: an --augment noise file edited since, or a --data or --val file of the same seed,
split and sample count but other contents (the reliability issue's settings-identity part)."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import ROOT, assert_one_line_error, cli, tiny_config, train_config
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import load_checkpoint, save_checkpoint
from depthnav.learn.data import read_meta
from depthnav.learn.train import train

NOISE = "preset: kinect\nhole_rate: 0.002\n"


def _strip(run: Path, *keys: str, entries: tuple[str, ...] = ()) -> None:
    """Rewrite the run's last.pt as a checkpoint of before ``keys`` (top-level) and the
    ``entries`` of its file records existed."""
    ckpt = load_checkpoint(run / "last.pt")
    for key in keys:
        ckpt.pop(key, None)
    for group in ("datasets", "val_datasets"):
        ckpt[group] = [{k: v for k, v in d.items() if k not in entries} for d in ckpt[group]]
    ckpt["dataset"] = {k: v for k, v in ckpt["dataset"].items() if k not in entries}
    save_checkpoint(run / "last.pt", {k: v for k, v in ckpt.items() if k not in ("format", "version")})


def test_an_edited_augment_file_is_refused_by_name(tmp_path, tiny_dataset, tiny_val):
    noise = tmp_path / "noise.yaml"
    noise.write_text(NOISE)
    run = tmp_path / "run"
    train(train_config(arch="compact", epochs=1, augment=str(noise)), tiny_dataset, tiny_val, run, progress=False)
    ckpt = load_checkpoint(run / "last.pt")
    assert ckpt["settings_files"]["augment"]["path"] == str(noise) and len(ckpt["settings_files"]["augment"]["sha256"]) == 64
    noise.write_text(NOISE.replace("0.002", "0.02"))
    line = f"augment file {noise} changed since the run's checkpoints were written; restore it, or start a new --out"
    with pytest.raises(DepthnavError, match="^" + line.replace(".", r"\.") + "$"):
        train(train_config(arch="compact", epochs=2, augment=str(noise)), tiny_dataset, tiny_val, run, resume=True,
              progress=False)
    args = ("train", "--config", str(ROOT / "configs" / "train_tiny.yaml"),
            "--arch", "compact", "--epochs", "2", "--augment", str(noise), "--data", str(tiny_dataset),
            "--val", str(tiny_val), "--out", str(run), "--resume")
    assert_one_line_error(cli(*args), line)
    # A checkpoint from before the hash was kept is still checked, by the noise it resolved to.
    _strip(run, "settings_files")
    with pytest.raises(DepthnavError, match="^" + line.replace(".", r"\.")):
        train(train_config(arch="compact", epochs=2, augment=str(noise)), tiny_dataset, tiny_val, run, resume=True,
              progress=False)
    noise.write_text(NOISE)  # restored: the run goes on
    result = train(train_config(arch="compact", epochs=2, augment=str(noise)), tiny_dataset, tiny_val, run,
                   resume=True, progress=False)
    assert result.epochs_run == 1


@pytest.fixture(scope="module")
def lookalikes(tmp_path_factory) -> tuple[Path, Path]:
    """A training and a held-out file of the tiny files' seed, split and sample count, with other
    scenes (two cans instead of three): what the old resume check took for the originals."""
    root = tmp_path_factory.mktemp("lookalikes")
    data, val = root / "tiny.h5", root / "tiny_val.h5"
    generate(tiny_config(samples=30, scene__n_cans=2), data, progress=False)
    generate(tiny_config(samples=20, split="test", scene__n_cans=2), val, progress=False)
    return data, val


def test_resume_refuses_another_file_of_the_same_seed_split_and_size(tmp_path, tiny_dataset, tiny_val,
                                                                      compact_runs, lookalikes):
    data, val = lookalikes
    assert read_meta(data, "perception").fingerprint != read_meta(tiny_dataset, "perception").fingerprint
    run = compact_runs.copy("collision_free", tmp_path / "run")
    ckpt = load_checkpoint(run / "last.pt")
    assert ckpt["datasets"][0]["fingerprint"] == read_meta(tiny_dataset, "perception").fingerprint
    assert ckpt["val_datasets"][0]["fingerprint"] == read_meta(tiny_val, "perception").fingerprint
    with pytest.raises(DepthnavError, match=rf"^--data {data} is not the file this run trained on \({tiny_dataset}: "
                                            "the same seed, split and samples, other contents\\); resume with"):
        train(train_config(arch="compact", epochs=2), data, tiny_val, run, resume=True, progress=False)
    with pytest.raises(DepthnavError, match=rf"^--val {val} is not the file this run validated on \({tiny_val}: "):
        train(train_config(arch="compact", epochs=2), tiny_dataset, val, run, resume=True, progress=False)


def test_resume_refuses_a_training_file_regenerated_in_place(tmp_path, tiny_val, lookalikes):
    data = tmp_path / "train.h5"
    generate(tiny_config(samples=30), data, progress=False)
    run = tmp_path / "run"
    train(train_config(arch="compact", epochs=1), data, tiny_val, run, progress=False)
    data.write_bytes(lookalikes[0].read_bytes())  # the same path, other scenes
    with pytest.raises(DepthnavError, match=rf"^--data {data} changed since the run trained on it .*; restore it, "
                                            "or start a new --out$"):
        train(train_config(arch="compact", epochs=2), data, tiny_val, run, resume=True, progress=False)


def test_a_checkpoint_without_fingerprints_still_resumes(tmp_path, tiny_dataset, tiny_val, compact_runs):
    run = compact_runs.copy("collision_free", tmp_path / "run")
    _strip(run, "settings_files", entries=("fingerprint",))
    result = train(train_config(arch="compact", epochs=2), tiny_dataset, tiny_val, run, resume=True, progress=False)
    assert result.epochs_run == 1
    assert load_checkpoint(run / "last.pt")["datasets"][0]["fingerprint"] == read_meta(tiny_dataset, "perception").fingerprint
