"""Bad input through the real command line: one line on stderr, non-zero exit, no traceback,
nothing at --out. The console entry point runs in this process (`cli`) except where the check
needs a process of its own (`run_cli`): an OpenGL backend chosen at import, and typer's usage
errors as the installed script's exit status."""

import h5py
import numpy as np
import pytest

from conftest import TINY, assert_one_line_error, cli, run_cli


@pytest.mark.parametrize("extra, pattern", [
    (["--set", "scene.n_canz=4"], "unknown config key 'scene.n_canz'"),
    (["--set", "scene.x_range=[5, 1]"], "scene.x_range [5.0, 1.0] is empty"),
    (["--set", "scene.can_radius=[-1, 0.2]"], "scene.can_radius [-1.0, 0.2] must be positive"),
    (["--set", "scene.n_cans=60", "--set", "scene.max_attempts=300"], "cannot place scene.n_cans=60"),
    (["--samples", "0"], "samples must be positive"),
    (["--samples", "-4"], "samples must be positive"),
    (["--workers", "0"], "--workers must be in 1.."),
    (["--split", "validation"], "split must be one of train, test"),
    (["--renderer", "vulkan"], "renderer must be one of gl, raycast"),
])
def test_bad_generate_input(tmp_path, extra, pattern):
    out = tmp_path / "out.h5"
    proc = cli("generate", "--config", str(TINY), "--out", str(out), *extra)
    assert_one_line_error(proc, pattern)
    assert not out.exists() and not (tmp_path / "out.h5.partial").exists()


def test_unwritable_and_missing_output_directories(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        proc = cli("generate", "--config", str(TINY), "--out", str(locked / "x.h5"))
        if proc.returncode == 0:  # root ignores permission bits: use a path under a file instead
            proc = cli("generate", "--config", str(TINY), "--out", str(TINY / "x.h5"))
            assert_one_line_error(proc, "does not exist")
        else:
            assert_one_line_error(proc, "not writable")
    finally:
        locked.chmod(0o700)
    proc = cli("generate", "--config", str(TINY), "--out", str(tmp_path / "no" / "such" / "x.h5"))
    assert_one_line_error(proc, "does not exist")


def test_existing_output_needs_overwrite(tmp_path, tiny_dataset):
    proc = cli("generate", "--config", str(TINY), "--out", str(tiny_dataset))
    assert_one_line_error(proc, "already exists; pass --overwrite")
    proc = cli("generate", "--config", str(TINY), "--out", str(tiny_dataset), "--resume")
    assert_one_line_error(proc, "already complete")


def test_missing_config_file(tmp_path):
    proc = cli("generate", "--config", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o.h5"))
    assert_one_line_error(proc, "does not exist")


@pytest.mark.parametrize("kind", ["corrupt", "foreign", "truncated"])
def test_inspect_and_resume_refuse_bad_files(tmp_path, tiny_dataset, kind):
    bad = tmp_path / "bad.h5"
    if kind == "corrupt":
        bad.write_bytes(b"this is not hdf5 at all" * 100)
        pattern = "is not an HDF5 file"
    elif kind == "foreign":
        with h5py.File(bad, "w") as f:
            f["images"] = np.zeros((2, 3))
        pattern = "is not a depthnav dataset"
    else:
        bad.write_bytes(tiny_dataset.read_bytes()[:5000])
        pattern = "bad.h5"
    assert_one_line_error(cli("inspect", str(bad)), pattern)
    assert_one_line_error(cli("generate", "--config", str(TINY), "--out", str(bad), "--resume"), pattern)
    assert bad.exists()  # a refused resume leaves the user's file alone


def test_resume_with_nothing_to_resume(tmp_path):
    proc = cli("generate", "--config", str(TINY), "--out", str(tmp_path / "n.h5"), "--resume")
    assert_one_line_error(proc, "nothing to resume")


def test_missing_opengl_backend_names_the_alternatives(tmp_path):
    out = tmp_path / "gl.h5"
    proc = run_cli("generate", "--config", str(TINY), "--out", str(out), "--renderer", "gl",
                   env={"MUJOCO_GL": "glfw", "DISPLAY": ""})
    assert_one_line_error(proc, "OpenGL rendering is unavailable")
    assert "--renderer analytic" in proc.stderr and "osmesa" in proc.stderr
    assert not out.exists()
    for renderer in ("raycast", None):  # the default (analytic) needs no OpenGL either
        chosen = ["--renderer", renderer] if renderer else []
        ok = run_cli("generate", "--config", str(TINY), "--samples", "4", "--out", str(out), "--overwrite", *chosen,
                     env={"MUJOCO_GL": "glfw", "DISPLAY": ""})
        assert ok.returncode == 0, ok.stderr


@pytest.mark.parametrize("args, pattern", [
    (["generate", "--samples", "abc", "--out", "x.h5"], "Invalid value for '--samples'"),
    (["generate", "--bogus", "1"], "No such option: --bogus"),
    (["bench", "train", "--steps", "x"], "(see depthnav bench train --help)"),
])
def test_usage_errors_are_one_line_too(args, pattern):
    assert_one_line_error(run_cli(*args), pattern)
