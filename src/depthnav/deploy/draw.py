"""The prediction picture: the depth image with rays fanned out from the robot along each
departure angle, coloured by confidence, raw beside goal-biased (the paper's figure).

Every fan uses one absolute colour scale, 0 (red) to 1 (green), the colour bar's: the raw
confidences and the goal-biased values (confidence x a Gaussian of the goal direction, itself in
[0, 1]) are drawn as they are, never rescaled to their own maximum (:func:`fan_panels`). The rays
are the floor points along each angle projected by the model's own camera and mount
(:func:`depthnav.camera.project_floor_points`), so they follow whatever mount the model has."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from depthnav.camera import angle_columns, project_floor_points
from depthnav.config import CameraConfig
from depthnav.deploy.prediction import Prediction
from depthnav.errors import DepthnavError
from depthnav.figures import pyplot, save_figure

RAY_LENGTHS = np.linspace(0.5, 5.0, 40)
"""Floor points along each ray, metres from the robot."""
CMAP = "RdYlGn"
"""The fans' colour map, over the absolute range 0-1."""


def fan_panels(p: Prediction) -> list[tuple[str, np.ndarray, list[int]]]:
    """(title, (A,) values on the absolute 0-1 colour scale, the numbered ranks) of each fan of
    ``p``: the raw confidences, and with a goal the goal-biased values as they are (not rescaled);
    a regression head's one ray."""
    if p.confidence is None:
        return [("regressed angle", _fan_values(p), p.top)]
    panels = [("raw confidence", p.confidence, p.top)]
    if p.biased is not None:
        panels.append((f"Gaussian goal bias (sigma {p.sigma:g} rad): confidence x Gaussian, unscaled", p.biased,
                       p.biased_top or p.top))
    return panels


def fan_colours(values: np.ndarray) -> np.ndarray:
    """(A, 4) RGBA of each ray: ``values`` on the absolute 0-1 scale (clipped there)."""
    import matplotlib

    return matplotlib.colormaps[CMAP](np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0))


def draw_prediction(p: Prediction, depth: np.ndarray, cam: CameraConfig, out: Path,
                    clean: np.ndarray | None = None, noise: str = "") -> None:
    """Draw ``p`` over the (H, W) depth image (metres) seen by camera ``cam`` to the PNG ``out``;
    with ``clean`` (the input before ``noise`` was added), that image first, beside."""
    import matplotlib

    plt = pyplot()

    panels = fan_panels(p)
    extra = clean is not None
    fig, axes = plt.subplots(1, len(panels) + extra, figsize=(6 * (len(panels) + extra), 4.6), squeeze=False)
    if clean is not None:
        axes[0][0].imshow(np.ma.masked_invalid(clean), cmap=_grey(), vmin=cam.min_range, vmax=cam.max_range)
        axes[0][0].set_title(f"clean input (the prediction saw it with {noise} noise)", fontsize=9)
    for ax, (title, values, ranks) in zip(axes[0][extra:], panels):
        draw_fan(ax, p, depth, cam, values, ranks)
        ax.set_title(f"{title}\n(green = confident, numbers = ranks, cyan = goal)", fontsize=9)
    scale = matplotlib.cm.ScalarMappable(norm=matplotlib.colors.Normalize(0.0, 1.0), cmap=CMAP)
    fig.colorbar(scale, ax=axes[0][extra:].tolist(), fraction=0.03, label="confidence (absolute, 0-1)")
    save_whole(fig, out, dpi=120)


def save_whole(fig: Any, out: Path, dpi: int) -> None:
    """Save ``fig`` as the PNG ``out``: written whole beside it, then renamed into place."""
    tmp = out.with_name(out.name + ".partial" + out.suffix)
    try:
        save_figure(fig, tmp, dpi=dpi)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)


def _grey() -> Any:
    import matplotlib

    return matplotlib.colormaps["gray_r"].with_extremes(bad="#1f3050")  # no return: dark blue


def draw_fan(ax: Any, p: Prediction, depth: np.ndarray, cam: CameraConfig, values: np.ndarray,
             ranks: list[int]) -> None:
    """The depth image with a floor ray per departure angle coloured by ``values`` (A,) on the
    absolute 0-1 scale, the ``ranks`` numbered and the goal's direction dashed."""
    ax.imshow(np.ma.masked_invalid(depth), cmap=_grey(), vmin=cam.min_range, vmax=cam.max_range)
    colours = fan_colours(values)
    for j, a in enumerate(p.angles):
        pts = np.stack([RAY_LENGTHS * np.cos(a), RAY_LENGTHS * np.sin(a)], axis=1)
        uv = project_floor_points(pts, cam)
        ax.plot(uv[:, 0], uv[:, 1], color=colours[j], linewidth=1.4)
    for rank, j in enumerate(ranks):
        pts = np.array([[5.0 * np.cos(p.angles[j]), 5.0 * np.sin(p.angles[j])]])
        u, v = project_floor_points(pts, cam)[0]
        ax.annotate(str(rank + 1), (u, v), color="white", fontsize=7, ha="center", va="bottom")
    if p.goal is not None:
        g = np.arctan2(p.goal[1], p.goal[0])
        ax.axvline(float(angle_columns(np.array([g]), cam)[0]), color="cyan", linestyle="--", linewidth=1)
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)


def _fan_values(p: Prediction) -> np.ndarray:
    if p.confidence is None:  # regression: one ray
        one = np.zeros(len(p.angles))
        one[p.top[0]] = 1.0
        return one
    return p.confidence


def contact_sheet(predictions: list[Prediction], images: list[np.ndarray], stamps: list[float], cam: CameraConfig,
                  out: Path, most: int = 16) -> None:
    """Up to ``most`` frames, evenly spaced over the recording, each with its confidence fan."""
    plt = pyplot()
    picked = np.unique(np.linspace(0, len(predictions) - 1, min(most, len(predictions))).round().astype(int))
    cols = min(4, len(picked))
    rows = int(np.ceil(len(picked) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, i in zip(axes.ravel(), picked):
        draw_fan(ax, predictions[i], images[i], cam, _fan_values(predictions[i]), predictions[i].top)
        ax.set_title(f"frame {i}, t = {stamps[i]:.2f} s", fontsize=8)
    fig.suptitle("recorded frames: green = confident, numbers = ranks", fontsize=10)
    fig.tight_layout()
    save_whole(fig, out, dpi=100)


def write_video(predictions: list[Prediction], images: list[np.ndarray], stamps: list[float], cam: CameraConfig,
                out: Path, fps: float = 10.0) -> None:
    """Every frame with its confidence fan, as an animated .gif (or .mp4 with imageio-ffmpeg)."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise DepthnavError("writing a video needs imageio: pip install 'depthnav[ros]'") from None
    if out.suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise DepthnavError(f"writing {out.name} needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                                "or give a .gif --video") from None
    plt = pyplot()
    frames = []
    for p, depth, stamp in zip(predictions, images, stamps):
        fig, ax = plt.subplots(figsize=(4.2, 3.8))
        draw_fan(ax, p, depth, cam, _fan_values(p), p.top)
        ax.set_title(f"t = {stamp:.2f} s", fontsize=9)
        fig.tight_layout()
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    tmp = out.with_name(out.name + ".partial" + out.suffix)
    try:
        tmp.open("wb").close()  # fails here, not inside imageio (whose writer retries the file as it is freed)
        if out.suffix == ".gif":
            imageio.mimsave(tmp, frames, duration=1000.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=fps)
        tmp.replace(out)
    except OSError as exc:
        raise DepthnavError(f"cannot write {out} ({exc.strerror}); choose a writable --video path") from None
    finally:
        if tmp.is_file():  # after an error or Ctrl-C (renamed away when complete)
            tmp.unlink()
