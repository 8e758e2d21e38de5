"""Per-pixel statistics over valid (non-NaN) depth values, streaming and mergeable.

Each pixel keeps (count, mean, M2) in float64 and blocks are combined with Chan et al.'s pairwise
update, so workers can summarise their own samples and the totals merge in any grouping; merging
in a fixed order gives bit-identical results.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PixelStats:
    """Running per-pixel statistics of images of one shape.

    Attributes:
        n_images: images seen (valid or not).
        count: (H, W) int64 number of valid values per pixel.
        mean: (H, W) float64 mean of the valid values (0 where none), metres.
        m2: (H, W) float64 sum of squared deviations from the mean, metres^2.
    """

    n_images: int
    count: np.ndarray
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, shape: tuple[int, int]) -> "PixelStats":
        return cls(0, np.zeros(shape, np.int64), np.zeros(shape), np.zeros(shape))

    @classmethod
    def of(cls, images: np.ndarray) -> "PixelStats":
        """Statistics of a block of images (N, H, W), NaN meaning invalid."""
        x = np.array(images, dtype=np.float64)  # a copy: invalid values are zeroed below
        valid = ~np.isnan(x)
        count = np.count_nonzero(valid, axis=0)
        x[~valid] = 0.0
        mean = x.sum(axis=0) / np.maximum(count, 1)
        x -= mean
        x[~valid] = 0.0
        m2 = np.einsum("ijk,ijk->jk", x, x)
        return cls(x.shape[0], count.astype(np.int64), mean, m2)

    def merge(self, other: "PixelStats") -> "PixelStats":
        """The statistics of both sets of images together (Chan's parallel update)."""
        n = self.count + other.count
        safe = np.maximum(n, 1)
        delta = other.mean - self.mean
        mean = np.where(n > 0, self.mean + delta * (other.count / safe), 0.0)
        m2 = self.m2 + other.m2 + delta * delta * (self.count * other.count / safe)
        return PixelStats(self.n_images + other.n_images, n, mean, m2)

    @property
    def std(self) -> np.ndarray:
        """(H, W) population standard deviation of the valid values (0 where none), metres."""
        return np.sqrt(np.where(self.count > 0, self.m2 / np.maximum(self.count, 1), 0.0))

    @property
    def valid_fraction(self) -> np.ndarray:
        """(H, W) share of images in which the pixel is valid."""
        return self.count / max(self.n_images, 1)
