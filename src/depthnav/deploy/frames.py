"""Any camera's depth frame in the model's image format: the one path every input of `depthnav
predict` takes (a .npy or PNG frame, a dataset image, each frame of a recording).

- The source camera: ``fx, fy, cx, cy`` in pixels (``--intrinsics``, a recording's camera_info,
  or the model's own when a frame has the model's size), with camera_info's lens distortion.
- Resampling: model pixel (v, u) looks along the normalised ray x = (u - cx) / fx,
  y = (v - cy) / fy of the model's camera; the source pixel on the same ray is
  u' = cx' + fx' xd, v' = cy' + fy' yd, where (xd, yd) is (x, y) distorted by the source's lens
  (:mod:`depthnav.deploy.distortion`; (x, y) itself for a pinhole camera), read at the nearest
  pixel, so no depth is invented across an edge. z-depth is unchanged: both cameras share the
  optical centre and axis, whatever the model camera's pitch and roll on the robot.
- Field of view: where the source sees less than the model on a side, the model pixels it does
  not see are no return (NaN) and a ``warning:`` line names the sides, as long as the shortfall
  on each axis is at most :data:`FOV_MARGIN` of the model's field of view there; beyond, the
  frame is refused.
- Range: returns outside the model camera's [min_range, max_range] become no return, as the
  simulator makes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from depthnav import camera_info
from depthnav.config import CameraConfig
from depthnav.deploy.distortion import MODELS, distort, is_distorted
from depthnav.errors import DepthnavError

FOV_MARGIN = 0.15
"""Largest shortfall of a frame's field of view on one axis (both sides together), as a share of
the model's field of view on that axis, that is padded with no return; beyond it a frame is refused."""
DEPTH_SCALES = {"mm": 1000.0, "tum": 5000.0, "m": 1.0}
"""``--depth-scale`` names -> stored units per metre: millimetres (16-bit PNG default), the TUM
RGB-D benchmark's fifths of a millimetre, metres (float .npy default)."""
DEPTH_SCALE_RANGE = (1e-3, 1e6)
"""Numbers ``--depth-scale`` takes, units per metre: kilometres to micrometres."""
AXES = (("horizontal", "left", "right"), ("vertical", "top", "bottom"))
OFF_CENTRE = 0.2
"""Largest distance of a camera's principal point from its frames' centre, as a share of their
width (height), not warned about: real cameras sit within a few per cent of it, and intrinsics
of another image size (640x480 ones given for 1280x960 frames) put it far off."""


@dataclass(frozen=True)
class Intrinsics:
    """A camera: focal lengths and principal point in pixels, image size in pixels (0: not yet
    known), and its lens distortion as camera_info gives it (ROS's model name and D)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 0
    height: int = 0
    distortion_model: str = ""
    distortion: tuple[float, ...] = ()


def camera_intrinsics(camera: CameraConfig) -> Intrinsics:
    """The model camera's intrinsics."""
    return Intrinsics(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height)


@dataclass
class InputOptions:
    """How to read a frame not made by the simulator: its camera and its units."""

    intrinsics: str | None = None
    """``fx,fy,cx,cy`` of the frame's camera, pixels."""
    depth_scale: str | None = None
    """Stored units per metre: mm, tum, m or a number (default mm for PNG, m for .npy)."""


def parse_intrinsics(text: str) -> Intrinsics:
    """``fx,fy,cx,cy`` in pixels, optionally followed by ``,width,height`` of the frames they are
    for (pixels; a frame of another size is then refused), or a one-line error."""
    parts = text.split(",")
    try:
        if len(parts) not in (4, 6):
            raise ValueError(text)
        fx, fy, cx, cy = (float(v) for v in parts[:4])
        width, height = (int(v) for v in parts[4:]) if len(parts) == 6 else (0, 0)
    except ValueError:
        raise DepthnavError(f"--intrinsics {text!r} must be four numbers fx,fy,cx,cy in pixels, optionally followed by "
                            "the frames' width,height (whole pixels), e.g. 615,615,319.5,239.5,640,480") from None
    if len(parts) == 6 and not (width > 0 and height > 0):
        raise DepthnavError(f"--intrinsics {text!r}: the frames' width and height must be positive pixels")
    if not (fx > 0 and fy > 0 and all(math.isfinite(v) for v in (fx, fy, cx, cy))):
        raise DepthnavError(f"--intrinsics {text!r}: fx and fy must be positive pixels, cx and cy finite")
    if width:
        problem = camera_info.pinhole_problem(width, height, fx, fy, cx, cy)
        if problem is not None:
            raise DepthnavError(f"--intrinsics {text!r}: {problem}; check fx,fy,cx,cy,width,height (pixels)")
    return Intrinsics(fx, fy, cx, cy, width, height)


def parse_depth_scale(text: str | None, default: float) -> float:
    """Units per metre of ``--depth-scale`` (a name of :data:`DEPTH_SCALES` or a positive
    number); ``default`` when not given."""
    if text is None:
        return default
    if text in DEPTH_SCALES:
        return DEPTH_SCALES[text]
    try:
        scale = float(text)
    except ValueError:
        scale = math.nan
    low, high = DEPTH_SCALE_RANGE
    if not (math.isfinite(scale) and low <= scale <= high):
        raise DepthnavError(f"--depth-scale {text!r} must be units per metre: mm (1000), tum (5000), m (1) "
                            f"or a number from {low:g} to {high:g}")
    return scale


def edge_angles(c: Intrinsics) -> dict[str, float]:
    """Degrees from the optical axis to each outer pixel edge of the image (left, right, top,
    bottom); negative when the principal point lies beyond that edge."""
    return camera_info.edge_angles(c.width, c.height, c.fx, c.fy, c.cx, c.cy)


def fov_text(c: Intrinsics) -> str:
    """``"55.0 x 42.6 deg"``: horizontal x vertical field of view."""
    e = edge_angles(c)
    return f"{e['left'] + e['right']:.1f} x {e['top'] + e['bottom']:.1f} deg"


def shortfalls(source: Intrinsics, model: Intrinsics, spec: str) -> dict[str, float]:
    """Degrees by which ``source`` sees less than ``model`` on each side (0 where it sees as much);
    a one-line error when an axis falls short by more than :data:`FOV_MARGIN` of the model's."""
    theirs, ours = edge_angles(source), edge_angles(model)
    short = {side: max(0.0, ours[side] - theirs[side]) for side in ours}
    beyond = []
    for axis, a, b in AXES:
        total = ours[a] + ours[b]
        if short[a] + short[b] > FOV_MARGIN * total + 1e-9:
            beyond.append(f"{axis}ly by {short[a] + short[b]:.1f} deg ({100 * (short[a] + short[b]) / total:.0f}% "
                          f"of the model's {total:.1f})")
    if beyond:
        raise DepthnavError(
            f"{spec}: its field of view ({fov_text(source)}, horizontal x vertical; {source.width}x{source.height} px, "
            f"fx {source.fx:g}, fy {source.fy:g}) falls short of the model's ({fov_text(model)}) "
            f"{' and '.join(beyond)}, more than the {100 * FOV_MARGIN:.0f}% padded with no return; use a camera "
            "that sees the model's view, or check --intrinsics or the camera_info")
    return short


@dataclass
class FrameMap:
    """Where each model pixel reads a source frame: built once per camera, applied per frame."""

    source: Intrinsics
    camera: CameraConfig
    rows: np.ndarray
    """(H, W) int source row of each model pixel (clipped into the image)."""
    cols: np.ndarray
    """(H, W) int source column of each model pixel (clipped into the image)."""
    covered: np.ndarray
    """(H, W) bool: the model pixel's ray lands inside the source image (else no return)."""
    warnings: list[str] = field(default_factory=list)
    """``warning:`` lines (without the prefix) for stderr: padding, distortion left in."""
    notes: list[str] = field(default_factory=list)
    """Lines for the report: the undistortion and its size."""

    def apply(self, depth: np.ndarray, spec: str) -> np.ndarray:
        """The (H, W) float32 model frame (metres, NaN = no return) of the source frame ``depth``
        (its camera's size, metres, NaN = no return)."""
        if depth.shape != (self.source.height, self.source.width):
            raise DepthnavError(f"{spec}: a frame is {depth.shape[1]}x{depth.shape[0]} but its camera is "
                                f"{self.source.width}x{self.source.height}; give --intrinsics for the frames' size")
        out = np.asarray(depth, dtype=np.float32)[self.rows, self.cols]
        out[~self.covered] = np.nan
        return cut_range(out, self.camera)


def cut_range(depth: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """``depth`` (metres) with every return outside [min_range, max_range] set to NaN (no return),
    as the simulator's sensor gives it; float32, a new array."""
    out = np.array(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        out[~((out >= camera.min_range) & (out <= camera.max_range))] = np.nan
    return out


def frame_map(source: Intrinsics, camera: CameraConfig, spec: str) -> FrameMap:
    """The resampling of frames of ``source`` (whose width and height must be set) to ``camera``;
    a one-line error when the source's field of view falls short by more than the margin."""
    model = camera_intrinsics(camera)
    _check_source(source, spec)
    short = shortfalls(source, model, spec)
    v, u = np.meshgrid(np.arange(camera.height, dtype=np.float64), np.arange(camera.width, dtype=np.float64),
                       indexing="ij")
    x, y = (u - model.cx) / model.fx, (v - model.cy) / model.fy
    distorted = is_distorted(source.distortion)
    undistort = distorted and source.distortion_model in MODELS
    with np.errstate(all="ignore"):  # a wild D overflows: _check_lens refuses what it gives
        xd, yd = distort(x, y, source.distortion_model, source.distortion) if undistort else (x, y)
        us, vs = source.cx + source.fx * xd, source.cy + source.fy * yd
        cols, rows = np.floor(us + 0.5), np.floor(vs + 0.5)
        covered = (cols >= 0) & (cols < source.width) & (rows >= 0) & (rows < source.height)
    fmap = FrameMap(source, camera, np.clip(np.nan_to_num(rows), 0, source.height - 1).astype(np.int64),
                    np.clip(np.nan_to_num(cols), 0, source.width - 1).astype(np.int64), covered)
    padded = int((~covered).sum())
    off = _off_centre(source, spec)
    if off is not None:
        fmap.warnings.append(off)
    if undistort:
        _check_lens(source, xd, yd, covered, spec)
    if padded and any(s > 0 for s in short.values()):
        fmap.warnings.append(_padding_warning(spec, short, model, padded))
    elif padded and undistort:
        fmap.warnings.append(f"{spec}: its lens distortion leaves {padded} model pixels "
                             f"({100 * padded / covered.size:.1f}%) outside its frames; they are padded with no return")
    if undistort:
        moved = np.hypot((us - (source.cx + source.fx * x))[covered], (vs - (source.cy + source.fy * y))[covered])
        fmap.notes.append(f"undistorted the frames' {source.distortion_model} lens distortion (D "
                          f"{', '.join(f'{c:g}' for c in source.distortion)}): it moves a ray by up to "
                          f"{float(moved.max(initial=0.0)):.1f} px within the model's view")
    elif distorted:
        fmap.warnings.append(f"{spec}: the camera_info's distortion model {source.distortion_model!r} is not one "
                             f"depthnav undoes ({', '.join(MODELS)}); its frames are read as a pinhole camera's")
    return fmap


def _check_source(source: Intrinsics, spec: str) -> None:
    """A one-line error unless ``source`` is a pinhole camera (:func:`depthnav.camera_info.pinhole_problem`:
    positive finite focal lengths, its principal point inside its image, a field of view under
    :data:`depthnav.camera_info.MAX_FOV` on each axis and no edge beyond
    :data:`depthnav.camera_info.MAX_EDGE_ANGLE` off axis) with finite distortion coefficients."""
    problem = camera_info.pinhole_problem(source.width, source.height, source.fx, source.fy, source.cx, source.cy)
    if problem is not None:
        raise DepthnavError(f"{spec}: {problem}; check --intrinsics fx,fy,cx,cy (pixels) or the camera_info")
    if not all(math.isfinite(c) for c in source.distortion):
        raise DepthnavError(f"{spec}: the camera_info's distortion coefficients D ({', '.join(map(str, source.distortion))}) "
                            "are not all finite numbers; calibrate the camera again, or give --intrinsics fx,fy,cx,cy "
                            "to read the frames as a pinhole camera's")


def _off_centre(source: Intrinsics, spec: str) -> str | None:
    """The warning (without ``warning: ``) for a principal point more than :data:`OFF_CENTRE` of
    the frames' size from their centre, or None."""
    off = max(abs(source.cx - (source.width - 1) / 2) / source.width,
              abs(source.cy - (source.height - 1) / 2) / source.height)
    if off <= OFF_CENTRE:
        return None
    return (f"{spec}: its camera's principal point ({source.cx:g}, {source.cy:g}) lies {100 * off:.0f}% of the frame "
            f"size from the centre of its {source.width}x{source.height} frames ({(source.width - 1) / 2:g}, "
            f"{(source.height - 1) / 2:g}); intrinsics of another image size? Give --intrinsics "
            "fx,fy,cx,cy,width,height to have the frames' size checked")


def _check_lens(source: Intrinsics, xd: np.ndarray, yd: np.ndarray, covered: np.ndarray, spec: str) -> None:
    """A one-line error unless the lens distortion's image (xd, yd) of the model's (H, W) pixel grid
    is a lens's: landing inside the frames for all but what the :data:`FOV_MARGIN` padding allows,
    and finite and never folded over (the image of each model pixel's neighbourhood keeps its
    orientation: the Jacobian's determinant stays positive)."""
    what = (f"{spec}: the camera_info's {source.distortion_model} distortion (D "
            f"{', '.join(f'{c:g}' for c in source.distortion)})")
    remedy = ("check its D (calibrate the camera again), or give --intrinsics fx,fy,cx,cy to read the frames as a "
              "pinhole camera's")
    lost = float((~covered).mean())
    if lost > 1 - (1 - FOV_MARGIN) ** 2:
        raise DepthnavError(f"{what} sends {100 * lost:.0f}% of the model's rays outside its frames, more than the "
                            f"{100 * FOV_MARGIN:.0f}% margin on each axis pads with no return; {remedy}")
    with np.errstate(all="ignore"):
        dxd_dv, dxd_du = np.gradient(xd)
        dyd_dv, dyd_du = np.gradient(yd)
        folded = ~(dxd_du * dyd_dv - dxd_dv * dyd_du > 0)  # NaN and inf included
    if folded.any():
        raise DepthnavError(f"{what} folds the model's view over on itself ({int(folded.sum())} of its pixels), which "
                            f"no lens does; {remedy}")


def _padding_warning(spec: str, short: dict[str, float], model: Intrinsics, padded: int) -> str:
    ours = edge_angles(model)
    parts = []
    for axis, a, b in AXES:
        total = ours[a] + ours[b]
        parts += [f"the {side} by {short[side]:.1f} deg ({100 * short[side] / total:.1f}% of the model's "
                  f"{total:.1f} deg {axis})" for side in (a, b) if short[side] > 0]
    return (f"{spec}: its field of view falls short of the model's at {' and '.join(parts)}; the {padded} model "
            "pixels it does not see are padded with no return (NaN)")


def source_for(shape: tuple[int, int], given: Intrinsics | None, camera: CameraConfig, spec: str) -> Intrinsics:
    """The camera of a single (H, W) frame: ``given`` (``--intrinsics``) at the frame's size (a
    one-line error when ``given`` names another size), else the model's own when the frame has
    the model's size; else a one-line error asking for it."""
    h, w = shape
    if given is not None:
        if given.width and (given.width, given.height) != (w, h):
            raise DepthnavError(f"{spec} is {w}x{h} but --intrinsics gives a {given.width}x{given.height} camera; give "
                                "the intrinsics of the frame's size (fx, cx scale with the width, fy, cy with the "
                                "height)")
        return replace(given, width=w, height=h)
    if (h, w) == (camera.height, camera.width):
        return camera_intrinsics(camera)
    raise DepthnavError(f"{spec} is {w}x{h} but the model takes {camera.width}x{camera.height} (width x height) "
                        "depth images; give the frame's camera with --intrinsics fx,fy,cx,cy (pixels) to resample it "
                        "to the model's")
