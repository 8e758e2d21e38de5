"""A damaged byte inside a file is an error naming the file, never a silently different result:
a dataset's uncompressed arrays (statistics, trajectories) carry HDF5's Fletcher-32 checksum
(its compressed chunks zlib's Adler-32), and a model file's or checkpoint's zip members their
CRC-32, which depthnav checks before torch reads the tensors (torch does not); an ONNX file the
SHA-256 export records in its metadata."""

from __future__ import annotations

import zipfile
from pathlib import Path

import h5py
import pytest

from conftest import assert_one_line_error, cli, tiny_config
from depthnav.generate.stage import generate


def _flip(path: Path, offset: int, out: Path) -> Path:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    out.write_bytes(bytes(data))
    return out


def _member_offset(path: Path, name_part: str) -> int:
    """Byte offset of the middle of the first zip member whose name contains ``name_part``."""
    with zipfile.ZipFile(path) as z:
        info = next(i for i in z.infolist() if name_part in i.filename and i.file_size > 64)
    with open(path, "rb") as fh:  # the local header: 30 bytes, then the name and the extra field
        fh.seek(info.header_offset + 26)
        name_len, extra_len = int.from_bytes(fh.read(2), "little"), int.from_bytes(fh.read(2), "little")
    return info.header_offset + 30 + name_len + extra_len + info.compress_size // 2


@pytest.mark.parametrize("array", ["stats/mean", "stats/count", "trajectories/poses"])
def test_a_flipped_byte_in_a_datasets_uncompressed_arrays_is_one_line(tmp_path, array):
    good = tmp_path / "good.h5"
    generate(tiny_config(samples=10), good, progress=False)
    with h5py.File(good, "r") as f:
        assert f[array].fletcher32
        offset = f[array].id.get_chunk_info(0).byte_offset + 100
    bad = _flip(good, offset, tmp_path / "bad.h5")
    assert_one_line_error(cli("inspect", str(bad)), "bad.h5")


def test_a_flipped_byte_in_a_model_file_or_checkpoint_is_one_line(tmp_path, compact_runs, tiny_val):
    model = compact_runs.model()
    bad_model = _flip(model, _member_offset(model, "/data/"), tmp_path / "bad_model.pt")
    proc = cli("predict", f"{tiny_val}:0", "--model", str(bad_model))
    assert_one_line_error(proc, "bad_model.pt is damaged")
    checkpoint = compact_runs.checkpoint()
    bad_ckpt = _flip(checkpoint, _member_offset(checkpoint, "/data/"), tmp_path / "bad_ckpt.pt")
    proc = cli("export", "--checkpoint", str(bad_ckpt), "--out", str(tmp_path / "m.pt"))
    assert_one_line_error(proc, "checkpoint")
    assert "bad_ckpt.pt is damaged" in proc.stderr and not (tmp_path / "m.pt").exists()


def test_a_flipped_byte_in_an_onnx_model_is_one_line(tmp_path, compact_runs, tiny_val):
    """ONNX has no checksum of its own: export records a SHA-256 of every other byte in the
    file's metadata, so a flipped weight, metadata or digest byte is an error, not another model."""
    pytest.importorskip("onnxruntime")
    import onnx

    from depthnav.deploy.export import export
    from depthnav.deploy.onnx_digest import DIGEST_KEY

    good = tmp_path / "good.onnx"
    export(compact_runs.checkpoint("collision_free"), good, "onnx", tiny_val)
    data = good.read_bytes()
    at = {"weights": len(data) // 2, "metadata": data.index(b'"generation"') + 3,
          "digest": data.index(DIGEST_KEY.encode()) + len(DIGEST_KEY) + 10}
    for name, offset in at.items():
        bad = _flip(good, offset, tmp_path / f"bad_{name}.onnx")
        assert_one_line_error(cli("predict", f"{tiny_val}:0", "--model", str(bad)), f"bad_{name}.onnx is damaged")
    assert cli("predict", f"{tiny_val}:0", "--model", str(good)).returncode == 0
    older = onnx.load(str(good))  # a file exported before the digest existed still loads, unchecked
    kept = [p for p in older.metadata_props if p.key != DIGEST_KEY]
    del older.metadata_props[:]
    older.metadata_props.extend(kept)
    onnx.save(older, str(tmp_path / "older.onnx"))
    assert cli("predict", f"{tiny_val}:0", "--model", str(tmp_path / "older.onnx")).returncode == 0
