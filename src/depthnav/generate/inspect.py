"""`depthnav inspect`: what is in a dataset file, and a picture of one sample."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.camera import project_floor_points
from depthnav.config import GenerateConfig
from depthnav.config.noise import noise_label, resolve_noise
from depthnav.dataset import (ANGLES, BACKDROP, CHECKERS, DEPTH, FROM_RUN, OBSTACLES, POSES, SOLIDS, STATE_VELOCITY,
                              STATS, label_key, open_dataset, stored_config)
from depthnav.errors import DepthnavError
from depthnav.figures import pyplot, save_figure
from depthnav.generate.on_policy import rollout_poses
from depthnav.labels import collision_free
from depthnav.noise import SensorNoise
from depthnav.objects import CYLINDER, HALF_A, KIND, X, Y, box_corners, unpad_solids
from depthnav.paths import require_new_file

HISTOGRAM_EDGES = np.arange(0.0, 5.5, 0.5)
"""Bin edges of the printed distance histogram, metres."""

SOLID_ALPHA = 0.5
"""Opacity of a mixed scene's solids in the top-down view (a table's legs show through its top)."""


@dataclass
class Summary:
    """The facts `inspect` prints, as plain data (also JSON-ready via ``as_dict``)."""

    path: str
    attrs: dict[str, Any]
    config_yaml: str
    angles: list[float]
    checkers: dict[str, dict[str, Any]]
    disagreement: float
    """Share of (sample, angle) pairs whose collision-free label differs between the checkers."""
    mean_valid_fraction: float

    def as_dict(self) -> dict[str, Any]:
        return dict(vars(self))


def summarize(path: Path) -> Summary:
    """Read a dataset's metadata and label statistics (not its images)."""
    with open_dataset(path) as f:
        threshold = float(f["labels"].attrs["collision_free_threshold"])
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()
                 if k not in ("config", "provenance", FROM_RUN)}
        attrs["provenance"] = json.loads(f.attrs["provenance"])
        if FROM_RUN in f.attrs:
            attrs[FROM_RUN] = json.loads(f.attrs[FROM_RUN])
        checkers: dict[str, dict[str, Any]] = {}
        free = {}
        for key in (STATS + "/mean", STATS + "/std", STATS + "/valid_fraction"):
            if not np.isfinite(f[key][:]).all():
                raise DepthnavError(f"{path} is damaged: {key} holds NaN or infinite values; regenerate it")
        for checker in CHECKERS:
            distance = f[label_key(checker, "distance")][:]
            if not np.isfinite(distance).all():
                raise DepthnavError(f"{path} is damaged: {label_key(checker, 'distance')} holds NaN or infinite "
                                    "distances; regenerate it")
            free[checker] = collision_free(distance, threshold)
            hist, _ = np.histogram(distance, bins=HISTOGRAM_EDGES)
            checkers[checker] = {
                "collision_free_per_angle": free[checker].mean(axis=0).round(4).tolist(),
                "collision_free_overall": float(free[checker].mean()),
                "images_with_no_free_angle": float((~free[checker].any(axis=1)).mean()),
                "mean_distance": float(distance.mean()),
                "distance_histogram": {"edges": HISTOGRAM_EDGES.tolist(), "counts": hist.tolist()},
            }
        return Summary(str(path), attrs, f.attrs["config"], f[ANGLES][:].round(4).tolist(),
                       checkers, float((free["perception"] != free["world"]).mean()),
                       float(f[STATS]["valid_fraction"][:].mean()))


def format_summary(s: Summary) -> str:
    """The human-readable report."""
    a, prov = s.attrs, s.attrs["provenance"]
    lines = [
        f"{s.path}: {a['n_samples']} samples, schema version {a['schema_version']}, split "
        f"{a['split']}, seed {a['seed']}, renderer {a['renderer']}",
        f"  made by depthnav {prov.get('version')} (commit {prov.get('git_commit')}), mujoco "
        f"{prov.get('mujoco')}, h5py {prov.get('h5py')}, on {prov.get('created')}",
        f"  mean valid-pixel fraction {s.mean_valid_fraction:.3f}",
        "  config:",
    ]
    if FROM_RUN in a:  # made from a navigate run's states
        run = a[FROM_RUN]
        lines.insert(3, f"  from run {run['run']} ({run['selected']} of its {run['run_states']} states, every "
                        f"{run['every']}, jitter {run['jitter']}; world {run['world']}, planners "
                        f"{', '.join(run.get('planners', []))}): sample i's trajectories start from "
                        "state/velocity[i]")
    if "shards" in a:  # a sharded dataset: virtual datasets over its shard files
        shards = json.loads(a["shards"])
        lines.insert(3, f"  sharded: virtual datasets over {len(shards)} files in {Path(shards[0]).parent}/")
    lines += ["    " + line for line in s.config_yaml.strip().splitlines()]
    step = max(1, len(s.angles) // 10)
    shown = list(range(0, len(s.angles), step))
    if shown[-1] != len(s.angles) - 1:
        shown.append(len(s.angles) - 1)
    lines.append("  collision-free fraction per angle (every %d-th angle):" % step)
    lines.append("    angle (rad) " + " ".join(f"{s.angles[i]:+6.2f}" for i in shown))
    for checker, c in s.checkers.items():
        row = " ".join(f"{c['collision_free_per_angle'][i]:6.2f}" for i in shown)
        lines.append(f"    {checker:<11} {row}")
    for checker, c in s.checkers.items():
        lines.append(f"  {checker}: collision-free {c['collision_free_overall']:.3f} of all angles, "
                     f"mean distance {c['mean_distance']:.2f} m, images with no free angle "
                     f"{c['images_with_no_free_angle']:.3f}")
        edges, counts = c["distance_histogram"]["edges"], c["distance_histogram"]["counts"]
        total = max(sum(counts), 1)
        for lo, hi, n in zip(edges[:-1], edges[1:], counts):
            bar = "#" * int(round(40 * n / total))
            lines.append(f"    {lo:3.1f}-{hi:3.1f} m {n:8d} {bar}")
    lines.append(f"  checkers disagree on {s.disagreement:.3f} of (sample, angle) collision-free labels")
    return "\n".join(lines)


@dataclass
class _Sample:
    """What the sample picture shows of one sample, read from the file."""

    cfg: GenerateConfig
    depth: np.ndarray
    """(H, W) depth image, metres, NaN = no return."""
    scene: np.ndarray
    """The cans (n, 4) or, for a mixed scene, the solids (m, 8)."""
    poses: np.ndarray
    """(A, P, 3) trajectory poses, metres and radians."""
    last: dict[str, np.ndarray]
    """Per checker, (A,) index of each trajectory's last free pose."""
    distance: dict[str, np.ndarray]
    """Per checker, (A,) distance to each trajectory's last free pose, metres."""
    threshold: float
    """The collision-free threshold, metres."""
    walls: np.ndarray
    """The standing backdrop walls (k, 8) solids, none when the file has no backdrop."""

    @property
    def mixed(self) -> bool:
        return self.cfg.scene.family == "mixed"


def draw_sample(path: Path, index: int, out: Path, noise: str = "none") -> None:
    """The paper's training-sample figure for sample ``index``: the depth image with each
    trajectory's collision-free poses (perception labels) projected into it in green, beside a
    top-down view of the scene (cans as circles; a mixed scene's solids as circles and turned
    rectangles) with both checkers' free stretches; with ``noise``, a noisy copy of the image
    (keyed by (0, index)) between them."""
    import matplotlib

    plt = pyplot()
    sample = _read_sample(path, index)
    cam = sample.cfg.camera
    setting = resolve_noise(noise, "--noise")
    noisy = SensorNoise(setting, cam, "inspect/noise").image(sample.depth, index) if noise != "none" else None
    ratios = [1.2, 1.2, 1] if noisy is not None else [1.2, 1]
    fig, axes = plt.subplots(1, len(ratios), figsize=(6 * len(ratios), 5), gridspec_kw={"width_ratios": ratios})
    cmap = matplotlib.colormaps["viridis"].copy()
    cmap.set_bad("black")
    if noisy is not None:
        axes[1].imshow(np.ma.masked_invalid(noisy), cmap=cmap, vmin=cam.min_range, vmax=cam.max_range)
        axes[1].set_title(f"the same image with {noise_label(noise)} sensor noise")
    _draw_depth(fig, axes[0], sample, index, cmap)
    _draw_top_down(axes[-1], sample)
    fig.tight_layout()
    save_figure(fig, out, dpi=110)


def _read_sample(path: Path, index: int) -> _Sample:
    """Sample ``index`` of the dataset at ``path``, or a one-line error when it is out of range."""
    with open_dataset(path) as f:
        n = f[DEPTH].shape[0]
        if not 0 <= index < n:
            raise DepthnavError(f"--index {index} is out of range; {path} holds samples 0..{n - 1}")
        cfg = stored_config(f)
        scene = unpad_solids(f[SOLIDS][index]) if cfg.scene.family == "mixed" else f[OBSTACLES][index]
        # a from-run file's sample i was labelled on the rollout from its own (v, w)
        poses = (rollout_poses(cfg.trajectory, cfg.robot, f[STATE_VELOCITY][index]) if STATE_VELOCITY in f
                 else f[POSES][:])
        return _Sample(cfg, f[DEPTH][index], scene, poses,
                       {c: f[label_key(c, "last_free_index")][index] for c in CHECKERS},
                       {c: f[label_key(c, "distance")][index] for c in CHECKERS},
                       float(f["labels"].attrs["collision_free_threshold"]),
                       unpad_solids(f[BACKDROP][index]) if BACKDROP in f else np.zeros((0, 8)))


def _draw_depth(fig: Any, ax: Any, sample: _Sample, index: int, cmap: Any) -> None:
    """The depth image with each trajectory's perception-free poses projected into it in green."""
    cam = sample.cfg.camera
    im = ax.imshow(np.ma.masked_invalid(sample.depth), cmap=cmap, vmin=cam.min_range, vmax=cam.max_range)
    fig.colorbar(im, ax=ax, label="depth (m), black = no return", fraction=0.04)
    poses, last = sample.poses, sample.last["perception"]
    for a in range(poses.shape[0]):
        uv = project_floor_points(poses[a, 1:last[a] + 1, :2], cam)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        ax.plot(uv[inside, 0], uv[inside, 1], ".", color="lime", markersize=1.5)
    ax.set_title(f"sample {index}: depth with perception-free poses (green)")
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)


def _draw_top_down(ax: Any, sample: _Sample) -> None:
    """The scene from above (x ahead, y to the left), the robot, the field of view, every
    trajectory and both checkers' free stretches."""
    from matplotlib.patches import Circle

    cam, poses = sample.cfg.camera, sample.poses
    if sample.mixed:
        for patch in solid_patches(sample.scene):
            ax.add_patch(patch)
    else:
        for x, y, r, _ in sample.scene:
            ax.add_patch(Circle((y, x), r, color="tab:brown", alpha=0.8))
    for patch in solid_patches(sample.walls, color="tab:gray"):
        ax.add_patch(patch)
    ax.add_patch(Circle((0, 0), sample.cfg.robot.radius, fill=False, color="black"))
    half_fov = np.arctan(cam.width / 2 / cam.fx)
    for side in (-1, 1):
        ax.plot([0, side * 6 * np.sin(half_fov)], [cam.mount_x, cam.mount_x + 6 * np.cos(half_fov)],
                "--", color="gray", linewidth=0.8)
    for a in range(poses.shape[0]):
        ax.plot(poses[a, :, 1], poses[a, :, 0], color="lightgray", linewidth=0.6)
        p = poses[a, :sample.last["perception"][a] + 1]
        ok = sample.distance["perception"][a] >= sample.threshold
        ax.plot(p[:, 1], p[:, 0], color="green" if ok else "orange", linewidth=0.9)
        w = poses[a, max(sample.last["world"][a], 0)]
        ax.plot(w[1], w[0], "x", color="tab:red", markersize=3)
    ax.set_xlim(3.5, -3.5)  # y to the left, as seen from behind the robot
    ax.set_ylim(-0.5, 6)
    ax.set_aspect("equal")
    ax.set_xlabel("y (m, left)")
    ax.set_ylabel("x (m, ahead)")
    ax.set_title("top-down: perception-free stretch (green >= %.1f m, orange shorter),\n"
                 "world checker's last free pose (red x), field of view (dashed)" % sample.threshold,
                 fontsize=9)


def solid_patches(solids: np.ndarray, color: str = "tab:brown") -> list[Any]:
    """Matplotlib patches of solids (m, 8) seen from above, in the top-down axes' (y, x) order:
    circles for cylinders, turned rectangles for boxes (backdrop walls: pass another color)."""
    from matplotlib.patches import Circle, Polygon

    patches = []
    for solid in solids:
        if solid[KIND] == CYLINDER:
            patches.append(Circle((solid[Y], solid[X]), solid[HALF_A], color=color, alpha=SOLID_ALPHA))
        else:
            patches.append(Polygon(box_corners(solid)[:, ::-1], closed=True, color=color, alpha=SOLID_ALPHA))
    return patches


def run(file: Path, png: Path | None, index: int | None, json_out: Path | None, noise: str = "none") -> str:
    """`depthnav inspect`: the summary to print; also the JSON and the picture (of sample
    ``index``, 0 by default; with ``noise``, a noisy copy beside) when asked."""
    if index is not None and png is None:
        raise DepthnavError(f"--index {index} chooses the sample drawn to --png; add --png FILE.png")
    if noise != "none" and png is None:
        raise DepthnavError(f"--noise {noise} draws a noisy copy beside the image in --png; add --png FILE.png")
    resolve_noise(noise, "--noise")
    index = 0 if index is None else index
    if json_out is not None:
        require_new_file(json_out, "--json", (".json",), (file,))
    if png is not None:
        require_new_file(png, "--png", (".png",), (file,))
    summary = summarize(file)
    lines = [format_summary(summary)]
    if json_out is not None:
        try:
            json_out.write_text(json.dumps(summary.as_dict(), indent=2, default=str))
        except OSError as exc:
            raise DepthnavError(f"cannot write {json_out} ({exc.strerror}); choose a writable --json path") from None
        lines.append(f"summary written to {json_out}")
    if png is not None:
        draw_sample(file, index, png, noise)
        lines.append(f"sample {index} drawn to {png}")
    return "\n".join(lines)
