"""Everything that defines a result is part of its identity: the contents (not the path) of each
settings file a run reads are hashed where the run is identified, so a rerun or --resume after
one of them changed refuses with one line naming the file, never mixing the two versions
(the reliability issue's settings-identity part). Training and navigate have theirs in
tests/learn/test_resume_identity.py and tests/navigate/test_resume_settings.py."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from conftest import TINY, assert_one_line_error, cli, tiny_config
from depthnav.errors import DepthnavError, Interrupted
from depthnav.generate import assemble
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import _manifest, generate
from depthnav.settings_files import changed_file, changed_line, file_records, refuse_changed

KINECT = "preset: kinect\n"
EDITED = "preset: kinect\nhole_rate: 0.05\n"


def _noise_file(tmp_path: Path, text: str = KINECT) -> Path:
    path = tmp_path / "noise.yaml"
    path.write_text(text)
    return path


def _interrupted(monkeypatch: pytest.MonkeyPatch, make: Callable[[], object], root: Path, after: int = 1) -> PartialRun:
    """Run ``make()`` (a generate run) and stop it with a Ctrl-C once ``after`` blocks are
    assembled, as a user's Ctrl-C would: the finished blocks stay in ``root`` (OUT.partial/)."""
    ready, seen = assemble.Assembler.ready, []

    def interrupting(self, blocks):
        seen.extend(blocks)
        if len(seen) > after:
            raise KeyboardInterrupt
        return ready(self, blocks)

    with monkeypatch.context() as patch:
        patch.setattr(assemble.Assembler, "ready", interrupting)
        with pytest.raises(Interrupted, match="finished blocks are kept"):
            make()
    partial = PartialRun(root)
    assert partial.exists and list(root.glob("block_*.npz"))
    return partial


def test_the_records_hash_contents_and_leave_presets_out(tmp_path):
    noise = _noise_file(tmp_path)
    records = file_records({"noise": str(noise), "augment": "kinect", "world": None}, ("kinect", "none"))
    assert list(records) == ["noise"] and records["noise"]["path"] == str(noise)
    assert len(records["noise"]["sha256"]) == 64
    noise.write_text(EDITED)
    now = file_records({"noise": str(noise)})
    assert changed_file(records, now) == ("noise", str(noise))
    assert changed_file(None, now) is None and changed_file({}, now) is None  # nothing recorded: nothing compared
    moved = {"noise": {"path": "elsewhere.yaml", "sha256": "0" * 64}}
    assert changed_file(moved, now) is None  # another path: the config says so, not this check
    assert changed_line("model:collision_free", "m.pt", "then", "fix it") == "model file m.pt changed since then; fix it"
    with pytest.raises(DepthnavError, match=f"^noise file {noise} changed since X; Y$"):
        refuse_changed(records, now, "X", "Y")


def test_a_noise_file_edited_after_an_interruption_is_refused_by_name(tmp_path, monkeypatch):
    noise = _noise_file(tmp_path)
    cfg = tiny_config(samples=30, noise=str(noise))
    out = tmp_path / "noisy.h5"
    partial = _interrupted(monkeypatch, lambda: generate(cfg, out, progress=False), partial_dir(out))
    blocks = sorted(partial.root.glob("block_*.npz"))
    assert blocks and partial.manifest()["files"]["noise"]["path"] == str(noise)
    noise.write_text(EDITED)
    line = f"noise file {noise} changed since the interrupted run in {partial.root}; restore it, or pass --overwrite"
    for resume in (False, True):  # the same command again, or with --resume
        with pytest.raises(DepthnavError, match="^" + line.replace(".", r"\.")):
            generate(cfg, out, resume=resume, progress=False)
    args = ("generate", "--config", str(TINY), "--samples", "30", "--noise", str(noise), "--out", str(out))
    assert_one_line_error(cli(*args), line)
    assert sorted(partial.root.glob("block_*.npz")) == blocks and not out.exists()  # nothing was mixed in
    # Restored, the run finishes from its kept blocks; --overwrite starts over with the new noise.
    noise.write_text(KINECT)
    assert generate(cfg, out, resume=True, progress=False).blocks_reused == len(blocks)
    with open_file(out) as f:
        assert json.loads(f.attrs["provenance"])["noise"]["parameters"]["hole_rate"] == 0.001
    reference = tmp_path / "straight.h5"
    generate(cfg, reference, progress=False)
    assert_same_depth(out, reference)


def test_a_clean_run_keeps_its_manifest_and_an_overwrite_takes_the_edited_file(tmp_path, monkeypatch):
    assert "files" not in _manifest(tiny_config(samples=30))  # a clean run's identity is what it always was
    noise = _noise_file(tmp_path)
    cfg = tiny_config(samples=30, noise=str(noise))
    out = tmp_path / "noisy.h5"
    _interrupted(monkeypatch, lambda: generate(cfg, out, progress=False), partial_dir(out))
    noise.write_text(EDITED)
    generate(cfg, out, overwrite=True, progress=False)
    with open_file(out) as f:
        assert json.loads(f.attrs["provenance"])["noise"]["parameters"]["hole_rate"] == 0.05


def test_a_from_run_file_refuses_an_edited_noise_file_too(tmp_path, monkeypatch):
    from depthnav.generate.from_run import generate_from_run

    noise = _noise_file(tmp_path)
    run, out = _tiny_navigate_run(tmp_path), tmp_path / "onpolicy.h5"
    overrides = [f"noise={noise}", "block_size=1"]
    _interrupted(monkeypatch, lambda: generate_from_run(run, out, overrides=overrides, progress=False), partial_dir(out))
    noise.write_text(EDITED)
    with pytest.raises(DepthnavError, match=f"^noise file {noise} changed since the interrupted run in "):
        generate_from_run(run, out, overrides=overrides, resume=True, progress=False)


def _tiny_navigate_run(tmp_path: Path) -> Path:
    """A navigate run of one short episode, its states recorded (what --from-run reads)."""
    out = tmp_path / "nav"
    proc = cli("navigate", "--scenes", "1", "--barrels", "3", "--planners", "exhaustive", "--knowledge", "perception",
               "--set", "planner.exhaustive.angles=20", "--set", "timeout=6", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def open_file(path: Path):
    import h5py

    return h5py.File(path, "r")


def assert_same_depth(a: Path, b: Path) -> None:
    with open_file(a) as x, open_file(b) as y:
        assert np.array_equal(x["depth"][:], y["depth"][:], equal_nan=True)


def test_a_worker_started_after_the_noise_file_changed_refuses(tmp_path):
    """A dask worker joining a run late builds its generator from the file as it is then: it
    must refuse rather than add blocks made with another noise to the run's parts."""
    from depthnav.config import dump_yaml
    from depthnav.generate.stage import block_worker
    from depthnav.trajectory import trajectory_poses

    noise = _noise_file(tmp_path)
    cfg = tiny_config(samples=4, noise=str(noise))
    partial = PartialRun(partial_dir(tmp_path / "o.h5"))
    partial.create(_manifest(cfg))
    poses = trajectory_poses(cfg.trajectory, cfg.robot)
    assert block_worker(dump_yaml(cfg), str(partial.root), poses) is not None  # unchanged: a worker as usual
    noise.write_text(EDITED)
    with pytest.raises(DepthnavError, match=f"noise file {noise} changed since the run in"):
        block_worker(dump_yaml(cfg), str(partial.root), poses)
