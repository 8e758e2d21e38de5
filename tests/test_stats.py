import warnings

import h5py
import numpy as np

from depthnav.stats import PixelStats


def test_merged_blocks_match_numpy_on_the_whole_array():
    rng = np.random.default_rng(0)
    images = rng.uniform(0.4, 5.0, (97, 6, 7))
    images[rng.random(images.shape) < 0.3] = np.nan
    images[:, 0, 0] = np.nan  # a pixel that is never valid
    stats = PixelStats.empty((6, 7))
    for start in range(0, 97, 10):
        stats = stats.merge(PixelStats.of(images[start:start + 10]))
    valid = ~np.isnan(images)
    assert stats.n_images == 97
    assert np.array_equal(stats.count, valid.sum(0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the never-valid pixel
        ref_mean, ref_std = np.nanmean(images, 0), np.nanstd(images, 0)
    mask = valid.any(0)
    assert np.allclose(stats.mean[mask], ref_mean[mask], rtol=0, atol=1e-12)
    assert np.allclose(stats.std[mask], ref_std[mask], rtol=0, atol=1e-12)
    assert stats.mean[0, 0] == 0 and stats.std[0, 0] == 0
    assert np.allclose(stats.valid_fraction, valid.mean(0))


def test_stored_stats_match_numpy_over_the_file(tiny_dataset):
    with h5py.File(tiny_dataset, "r") as f:
        depth = f["depth"][:].astype(np.float64)
        valid = ~np.isnan(depth)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # never-valid pixels
            mean, std = np.nanmean(depth, 0), np.nanstd(depth, 0)
        mask = valid.any(0)
        assert mask.mean() > 0.3
        assert np.allclose(f["stats/mean"][:][mask], mean[mask], rtol=0, atol=1e-12)
        assert np.allclose(f["stats/std"][:][mask], std[mask], rtol=0, atol=1e-12)
        assert np.allclose(f["stats/valid_fraction"][:], valid.mean(0))
        assert f["stats"].attrs["n_images"] == depth.shape[0]
