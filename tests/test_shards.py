"""`generate --shard-size`: shard files plus a top-level file of HDF5 virtual datasets that reads
exactly like the one-file dataset of the same config and seed."""

from __future__ import annotations

import json
import re
import warnings

import h5py
import numpy as np
import pytest
import torch

from conftest import assert_one_line_error, cli, dataset_arrays, tiny_config
from depthnav.dataset import open_dataset
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate, shard_dir
from depthnav.generate.stats_tree import StatsTree
from depthnav.learn.data import DepthDataset, read_meta, targets_for
from depthnav.stats import PixelStats


def test_a_sharded_dataset_reads_exactly_like_one_file(tmp_path):
    cfg = tiny_config(samples=50)
    one, sharded = tmp_path / "one.h5", tmp_path / "sharded.h5"
    generate(cfg, one, progress=False)
    generate(cfg, sharded, workers=2, progress=False, shard_size=20)
    shards = sorted(shard_dir(sharded).iterdir())
    assert [p.name[:12] for p in shards] == ["shard-00000-", "shard-00001-", "shard-00002-"]
    assert len({p.name[12:] for p in shards}) == 1 and re.fullmatch(r"[0-9a-f]{8}\.h5", shards[0].name[12:])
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
    first = sorted(p.name for p in shard_dir(out).iterdir())
    generate(cfg, out, progress=False, overwrite=True, shard_size=20)
    (only,) = [p.name for p in shard_dir(out).iterdir()]  # the old shards are gone
    assert only.startswith("shard-00000-") and only not in first
    generate(cfg, out, progress=False, overwrite=True)  # one file again: the old shards go
    assert not shard_dir(out).exists() and not h5py.File(out)["depth"].is_virtual
    proc = cli("generate", "--config", "configs/generate_tiny.yaml", "--samples", "20", "--out",
               str(tmp_path / "e.h5"), "--shard-size", "15")
    assert_one_line_error(proc, "--shard-size 15 must be a positive multiple of block_size (10)")
    assert not (tmp_path / "e.h5").exists() and not (tmp_path / "e.shards").exists()


def _dyadic(leaves: list[PixelStats], start: int, size: int) -> PixelStats:
    """Reference of the merge order, written apart from StatsTree: the blocks [start, start + size)
    (size a power of two, cut at the block count) as the left half merged with the right half."""
    if size == 1:
        return leaves[start]
    half = size // 2
    left = _dyadic(leaves, start, half)
    return left if start + half >= len(leaves) else left.merge(_dyadic(leaves, start + half, half))


def test_the_merge_tree_gives_the_same_bits_whoever_merges_and_in_any_order():
    rng = np.random.default_rng(3)
    for n_blocks in (1, 2, 3, 5, 8, 13):
        sizes = rng.integers(1, 9, n_blocks)
        images = rng.uniform(0.4, 5.0, (int(sizes.sum()), 4, 5))
        images[rng.random(images.shape) < 0.3] = np.nan
        images[:, 0, 0] = np.nan  # never valid
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        leaves = [PixelStats.of(images[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
        want = _dyadic(leaves, 0, 1 << (n_blocks - 1).bit_length())
        in_order, shuffled, by_shards = StatsTree(n_blocks), StatsTree(n_blocks), StatsTree(n_blocks)
        for b in range(n_blocks):
            in_order.add(0, b, leaves[b])
        for b in rng.permutation(n_blocks):
            shuffled.add(0, int(b), leaves[b])
        summaries = []
        for first in range(0, n_blocks, 3):  # "shards" of 3 blocks, each summarised by its own tree
            own = StatsTree(n_blocks)
            for b in range(first, min(first + 3, n_blocks)):
                own.add(0, b, leaves[b])
            summaries.append(own.summary())
        for nodes in reversed(summaries):  # as shard tasks may finish
            by_shards.add_all(nodes)
        for tree in (in_order, shuffled, by_shards):
            got = tree.root()
            assert got.n_images == len(images) and np.array_equal(got.count, want.count)
            assert np.array_equal(got.mean, want.mean) and np.array_equal(got.m2, want.m2)  # bit for bit
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the never-valid pixel
            mean, std = np.nanmean(images, 0), np.nanstd(images, 0)
        ok = ~np.isnan(mean)
        assert np.allclose(want.mean[ok], mean[ok], rtol=0, atol=1e-12)
        assert np.allclose(want.std[ok], std[ok], rtol=0, atol=1e-12) and want.mean[0, 0] == 0


def test_a_missing_shard_is_one_clear_line_not_silent_fill_values(tmp_path):
    out = tmp_path / "d.h5"
    generate(tiny_config(samples=30), out, progress=False, shard_size=10)
    lost = sorted(shard_dir(out).iterdir())[1]
    lost.unlink()
    with h5py.File(out) as f:  # what HDF5 alone does: the lost samples read as the fill value
        assert np.isnan(f["depth"][10:20]).all() and not np.isnan(f["depth"][:10]).all()
    with pytest.raises(DepthnavError, match=r"1 of its 3 shard files are missing \(e\.g\. .*" + lost.name):
        open_dataset(out)
    proc = cli("inspect", str(out))
    assert_one_line_error(proc, "move it together with its d.shards/ directory")
