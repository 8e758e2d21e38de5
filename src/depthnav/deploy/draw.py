"""The prediction picture: the depth image with rays fanned out from the robot along each
departure angle, coloured by confidence, raw beside goal-biased (the paper's figure)."""

from __future__ import annotations

from pathlib import Path
import numpy as np

from depthnav.camera import angle_columns, project_floor_points
from depthnav.config import CameraConfig
from depthnav.deploy.predict import Prediction
from depthnav.figures import pyplot, save_figure

RAY_LENGTHS = np.linspace(0.5, 5.0, 40)
"""Floor points along each ray, metres from the robot."""


def draw_prediction(p: Prediction, depth: np.ndarray, cam: CameraConfig, out: Path) -> None:
    """Draw ``p`` over the (H, W) depth image (metres) seen by camera ``cam`` to the PNG ``out``."""
    import matplotlib

    plt = pyplot()

    panels = [("raw confidence", p.confidence)]
    if p.biased is not None:
        panels.append((f"Gaussian goal bias (sigma {p.sigma:g} rad)", p.biased / max(p.biased.max(), 1e-12)))
    if p.confidence is None:  # regression: one ray
        one = np.zeros(len(p.angles))
        one[p.top[0]] = 1.0
        panels = [("regressed angle", one)]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4.6), squeeze=False)
    cmap = matplotlib.colormaps["RdYlGn"]
    grey = matplotlib.colormaps["gray_r"].copy()
    grey.set_bad("#1f3050")  # no return: dark blue
    for ax, (title, values) in zip(axes[0], panels):
        ax.imshow(np.ma.masked_invalid(depth), cmap=grey, vmin=cam.min_range, vmax=cam.max_range)
        for j, a in enumerate(p.angles):
            pts = np.stack([RAY_LENGTHS * np.cos(a), RAY_LENGTHS * np.sin(a)], axis=1)
            uv = project_floor_points(pts, cam)
            ax.plot(uv[:, 0], uv[:, 1], color=cmap(float(values[j])), linewidth=1.4)
        for rank, j in enumerate(p.biased_top if "bias" in title and p.biased_top else p.top):
            pts = np.array([[5.0 * np.cos(p.angles[j]), 5.0 * np.sin(p.angles[j])]])
            u, v = project_floor_points(pts, cam)[0]
            ax.annotate(str(rank + 1), (u, v), color="white", fontsize=7, ha="center", va="bottom")
        if p.goal is not None:
            g = np.arctan2(p.goal[1], p.goal[0])
            ax.axvline(float(angle_columns(np.array([g]), cam)[0]), color="cyan", linestyle="--", linewidth=1)
        ax.set_xlim(-0.5, cam.width - 0.5)
        ax.set_ylim(cam.height - 0.5, -0.5)
        ax.set_title(f"{title}\n(green = confident, numbers = ranks, cyan = goal)", fontsize=9)
    fig.colorbar(matplotlib.cm.ScalarMappable(cmap=cmap), ax=axes[0].tolist(), fraction=0.03, label="confidence")
    save_figure(fig, out, dpi=120)
