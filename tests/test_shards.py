"""`generate --shard-size`: shard files plus a top-level file of HDF5 virtual datasets that reads
exactly like the one-file dataset of the same config and seed."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import torch

from conftest import assert_one_line_error, cli, dataset_arrays, tiny_config
from depthnav.dataset import open_dataset
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate, shard_dir
from depthnav.learn.data import DepthDataset, read_meta, targets_for


def test_a_sharded_dataset_reads_exactly_like_one_file(tmp_path):
    cfg = tiny_config(samples=50)
    one, sharded = tmp_path / "one.h5", tmp_path / "sharded.h5"
    generate(cfg, one, progress=False)
    generate(cfg, sharded, workers=2, progress=False, shard_size=20)
    shards = sorted(shard_dir(sharded).iterdir())
    assert [p.name for p in shards] == ["shard-00000.h5", "shard-00001.h5", "shard-00002.h5"]
    a, b = dataset_arrays(one), dataset_arrays(sharded)
    assert sorted(a) == sorted(b)
    for key in a:  # every array, the merged statistics included
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    with h5py.File(sharded) as f, h5py.File(one) as g:
        assert f["depth"].is_virtual and f["labels/world/distance"].is_virtual
        assert json.loads(f.attrs["shards"]) == [f"sharded.shards/{p.name}" for p in shards]
        assert f.attrs["config"] == g.attrs["config"] and json.loads(f.attrs["provenance"])["shard_size"] == 20
    for k, shard in enumerate(shards):  # each shard is a dataset of its own consecutive samples
        with open_dataset(shard) as f:
            n = int(f.attrs["n_samples"])
            assert n == (20 if k < 2 else 10) and int(f.attrs["shard_first_sample"]) == 20 * k
            assert np.array_equal(f["depth"][:], a["depth"][20 * k:20 * k + n], equal_nan=True)
    # Training reads it unchanged, from the file and decompressed into memory.
    meta = read_meta(sharded, "perception")
    assert meta.n_samples == 50 and np.array_equal(meta.distance, read_meta(one, "perception").distance)
    targets = targets_for(meta, "collision_free", 0.05)
    batch = [3, 27, 41, 19]
    want = DepthDataset(one, targets).__getitems__(batch)[0]
    for in_memory in (False, True):
        got = DepthDataset(sharded, targets, in_memory).__getitems__(batch)[0]
        assert torch.equal(torch.nan_to_num(got, nan=-1.0), torch.nan_to_num(want, nan=-1.0))
    # The whole directory can move: the shards are named relative to the top-level file.
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    sharded.rename(moved / sharded.name)
    shard_dir(sharded).rename(shard_dir(moved / sharded.name))
    assert np.array_equal(dataset_arrays(moved / sharded.name)["depth"], a["depth"], equal_nan=True)


def test_shards_are_replaced_only_with_overwrite_and_bad_sizes_are_refused(tmp_path):
    cfg = tiny_config(samples=20)
    out = tmp_path / "d.h5"
    generate(cfg, out, progress=False, shard_size=10)
    with pytest.raises(DepthnavError, match=r"d.shards already exists; pass --overwrite"):
        generate(cfg, tmp_path / "d.h5", progress=False, shard_size=10)
    generate(cfg, out, progress=False, overwrite=True, shard_size=20)
    assert [p.name for p in shard_dir(out).iterdir()] == ["shard-00000.h5"]
    generate(cfg, out, progress=False, overwrite=True)  # one file again: the old shards go
    assert not shard_dir(out).exists() and not h5py.File(out)["depth"].is_virtual
    proc = cli("generate", "--config", "configs/generate_tiny.yaml", "--samples", "20", "--out",
               str(tmp_path / "e.h5"), "--shard-size", "15")
    assert_one_line_error(proc, "--shard-size 15 must be a positive multiple of block_size (10)")
    assert not (tmp_path / "e.h5").exists() and not (tmp_path / "e.shards").exists()
