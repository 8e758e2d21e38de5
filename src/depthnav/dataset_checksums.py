"""The checksums of a dataset's uncompressed arrays, verified when a file is opened.

The per-pixel statistics and the trajectory family are stored uncompressed, with HDF5's
Fletcher-32 filter; the depth images and per-sample arrays are zlib-compressed, whose Adler-32
HDF5 checks as it inflates a chunk. Reading the small checksummed arrays once at open (about
0.5 MB for a 140x120 camera) turns a damaged byte there into one line naming the file, before
any reader (inspect, train, evaluate) uses a silently different mean, std or pose.
"""

from __future__ import annotations

import h5py

CHECKSUMMED = ("stats/mean", "stats/std", "stats/valid_fraction", "stats/count",
               "trajectories/angles", "trajectories/poses", "trajectories/times")
"""The datasets written with ``fletcher32=True`` (files from before the filter have none: skipped)."""


def checksum_failure(f: h5py.File) -> str | None:
    """'a checksum fails in KEY' for the first checksummed array of ``f`` whose stored bytes do
    not match their Fletcher-32, or None when all hold (or carry no checksum)."""
    for key in CHECKSUMMED:
        if key not in f or not isinstance(f[key], h5py.Dataset) or not f[key].fletcher32:
            continue
        try:
            f[key][()]
        except OSError:
            return f"a checksum fails in {key}: its bytes were damaged after it was written"
    return None
